"""KPConv's previous recipe against today's, at seeds 42, 1 and 3 (the twenty-second).

    python experiments/occlusion_seeds/plot_recipe.py   # -> experiments/occlusion_seeds/recipe.png

Previous: `aug=all` with the adopted decoder (local peak). Today's: `aug=all_occlusion`
with the heat fits blended. Four panels, each seed's pair side by side: the clean test,
the occluded keypoint (its two main cameras dropped), a lost lower camera row (the leg
tops' RMSE, the mean of the right and left rows) and the mean RMSE over the transfer
benchmark's 20 out-of-distribution collections. Seed 3 is the test; 42 and 1 were
measured before it.
"""
import json
import sys
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

HERE = Path(__file__).resolve().parent
EXP = HERE.parent
sys.path.insert(0, str(HERE))
from score import transfer_errors  # noqa: E402

#: seed -> arm -> (robustness.json, its checkpoint label or None, transfer npz)
RUNS = {
    42: {"previous": (EXP / "heat_fit/faults_thirteenth/robustness.json", "kp_fit13",
                      EXP / "transfer/v5_mirror_heat_fit_thirteenth/raw/kpconv_make_train_v5_s42.npz"),
         "today": (HERE / "blend_kpconv_all_occlusion_s42/robustness.json", None,
                   EXP / "transfer/v5_occlusion_blend/raw/kpconv_all_occlusion_s42.npz")},
    1: {"previous": (HERE / "faults_kpconv_all_s1/robustness.json", None,
                     HERE / "transfer_kpconv_s1/raw/kpconv_all_s1.npz"),
        "today": (HERE / "blend_kpconv_all_occlusion_s1/robustness.json", None,
                  EXP / "transfer/v5_occlusion_blend/raw/kpconv_all_occlusion_s1.npz")},
    3: {"previous": (HERE / "faults_kpconv_all_s3/robustness.json", None,
                     HERE / "transfer_kpconv_s3/raw/kpconv_all_s3.npz"),
        "today": (HERE / "faults_kpconv_occblend_s3/robustness.json", None,
                  HERE / "transfer_kpconv_s3/raw/kpconv_occblend_s3.npz")},
}
PANELS = ("clean test", "occluded keypoint\n(2 cameras)", "lost lower row\n(leg tops)", "mean of 20\nOOD collections")


def values(faults: Path, label: str | None, transfer: Path) -> list[float]:
    data = json.loads(faults.read_text())
    ck = next(c for c in data["checkpoints"] if label is None or c["label"] == label)
    rows = {(r["fault"], r["severity"]): r for r in ck["rows"]}
    _, ood = transfer_errors(transfer)
    return [rows["clean", "-"]["rmse_all_cm"], rows["drop_keypoint", "2 cameras"]["rmse_affected_cm"],
            0.5 * (rows["row", "right_lower"]["rmse_affected_cm"] + rows["row", "left_lower"]["rmse_affected_cm"]),
            ood]


def main() -> None:
    got = {s: {a: values(*paths) for a, paths in arms.items()} for s, arms in RUNS.items()}
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.4))
    x = np.arange(len(RUNS))
    for i, (ax, title) in enumerate(zip(axes, PANELS)):
        prev = [got[s]["previous"][i] for s in RUNS]
        today = [got[s]["today"][i] for s in RUNS]
        ax.bar(x - 0.2, prev, 0.4, color="0.65", label="aug=all, local peak (previous)")
        ax.bar(x + 0.2, today, 0.4, color="tab:blue", label="aug=all_occlusion + blend (today)")
        for xi, (p, t) in enumerate(zip(prev, today)):
            ax.text(xi - 0.2, p, f"{p:.2f}", ha="center", va="bottom", fontsize=7)
            ax.text(xi + 0.2, t, f"{t:.2f}", ha="center", va="bottom", fontsize=7)
        ax.set_xticks(x, [f"seed {s}" + (" (test)" if s == 3 else "") for s in RUNS], fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.set_ylim(0, max(prev + today) * 1.18)
        if i == 0:
            ax.set_ylabel("RMSE (cm), 136 test scans")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.suptitle("KPConv's recipe: previous and today's, three seeds (synthetic test collection, mirror heats)", fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    out = HERE / "recipe.png"
    fig.savefig(out, dpi=110)
    print(out)
    for s in RUNS:
        print(s, " ".join(f"{p:.3f}->{t:.3f}" for p, t in zip(got[s]["previous"], got[s]["today"])))


if __name__ == "__main__":
    main()
