"""The seventeenth's picture: the recipe's seed-42 models against aug=all_occlusion's.

    python experiments/heat_fit/plot_seventeenth.py   # -> experiments/heat_fit/seventeenth.png

Left: the test faults (robustness.json of faults_thirteenth/ and faults_seventeenth_*/):
the clean error, the occluded keypoint with 1 and 2 cameras dropped and the leg tops of a
lost lower row. Right: each transfer collection's RMSE (transfer.json of
transfer/v5_mirror_heat_fit_thirteenth/ and transfer/v5_occlusion_s42/), recipe on x,
candidate on y: below the diagonal the candidate is better.
"""
import json
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

HERE = Path(__file__).parent
EXP = HERE.parent
ROWS = [("clean", "-", "clean"), ("drop_keypoint", "1 camera", "occluded,\n1 camera"),
        ("drop_keypoint", "2 cameras", "occluded,\n2 cameras"),
        ("row", "right_lower", "lost row,\nright lower"), ("row", "left_lower", "lost row,\nleft lower")]
MODELS = [("PointNet++", "pn2_fit13", "pointnet2", "pointnet2_make_train_v5_s42", "pointnet2_occ_s42"),
          ("KPConv", "kp_fit13", "kpconv", "kpconv_make_train_v5_s42", "kpconv_occ_s42")]


def fault_values(path: Path, label: str | None) -> list[float]:
    data = json.loads(path.read_text())
    ck = next(c for c in data["checkpoints"] if label is None or c["label"] == label)
    rows = {(r["fault"], r["severity"]): r for r in ck["rows"]}
    return [rows[(f, s)]["rmse_all_cm" if f == "clean" else "rmse_affected_cm"] for f, s, _ in ROWS]


def transfer_values(path: Path, label: str) -> dict[str, float]:
    scores = json.loads(path.read_text())["scores"][label]
    return {k: v["shape"]["rmse_cm"] for k, v in scores.items() if k != "in_distribution"}


def main() -> None:
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [1.6, 1]})
    x = np.arange(len(ROWS))
    colours = {"PointNet++": ("#9ecae1", "#08519c"), "KPConv": ("#fdae6b", "#a63603")}
    for i, (name, base_label, short, _, _) in enumerate(MODELS):
        base = fault_values(HERE / "faults_thirteenth" / "robustness.json", base_label)
        cand = fault_values(HERE / f"faults_seventeenth_{short}" / "robustness.json", None)
        for j, (vals, arm) in enumerate([(base, "aug=all"), (cand, "aug=all_occlusion")]):
            ax.bar(x + (2 * i + j - 1.5) * 0.2, vals, 0.2, color=colours[name][j],
                   label=f"{name}, {arm}")
    ax.set_xticks(x, [r[2] for r in ROWS])
    ax.set_ylabel("RMSE of the affected keypoints [cm]")
    ax.set_title("Test faults (136 scans, seed 42)")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(axis="y", alpha=0.3)
    lo, hi = 2.2, 4.4
    for name, _, _, base_label, cand_label in MODELS:
        b = transfer_values(EXP / "transfer" / "v5_mirror_heat_fit_thirteenth" / "transfer.json", base_label)
        c = transfer_values(EXP / "transfer" / "v5_occlusion_s42" / "transfer.json", cand_label)
        keys = sorted(b)
        bx.scatter([b[k] for k in keys], [c[k] for k in keys], s=18, color=colours[name][1],
                   label=f"{name}: mean {np.mean([b[k] for k in keys]):.2f} -> {np.mean([c[k] for k in keys]):.2f} cm")
    bx.plot([lo, hi], [lo, hi], color="grey", lw=1)
    bx.set_xlim(lo, hi), bx.set_ylim(lo, hi)
    bx.set_xlabel("aug=all: RMSE [cm]"), bx.set_ylabel("aug=all_occlusion: RMSE [cm]")
    bx.set_title("20 transfer collections (24 scans each)")
    bx.legend(fontsize=8, loc="upper left")
    bx.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(HERE / "seventeenth.png", dpi=110)


if __name__ == "__main__":
    main()
