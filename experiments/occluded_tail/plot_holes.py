"""holes.png: the occluded keypoint's RMSE by the size of its hole, from anatomy_*.txt.

    python experiments/occluded_tail/plot_holes.py
"""
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

HERE = Path(__file__).parent
BINS = ["0-1", "1-2", "2-4", ">= 4"]
ARMS = {  # label -> file stem, per model
    "PointNet++ (bundled)": [("default herd, its decoder", "anatomy_pointnet2_bundled_test"),
                             ("walking herd, the default herd's decoder", "anatomy_pointnet2_bundled_stored_walk_test"),
                             ("walking herd, the walking herd's decoder", "anatomy_pointnet2_bundled_walk_decoder_walk_test")],
    "KPConv recipe, seed 42": [("default herd, its decoder", "anatomy_kpconv_s42_test"),
                               ("walking herd, the default herd's decoder", "anatomy_kpconv_s42_stored_walk_test"),
                               ("walking herd, the walking herd's decoder", "anatomy_kpconv_s42_walk_decoder_walk_test")],
}


def table(stem):
    rows = [l.split("|")[1:-1] for l in (HERE / f"{stem}.txt").read_text().splitlines()
            if l.startswith("| ") and l.split("|")[1].strip().endswith(" cm")]
    return [float(r[2]) for r in rows], [float(r[3]) for r in rows]   # decoder, placed from the true others


fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
for ax, (model, arms) in zip(axes, ARMS.items()):
    for (label, stem), c in zip(arms, ("tab:gray", "tab:blue", "tab:orange")):
        dec, place = table(stem)
        ax.plot(BINS, dec, "o-", color=c, label=label)
        if "walking herd's decoder" in label or label.startswith("default"):
            ax.plot(BINS, place, "s:", color=c, alpha=0.8,
                    label=f"{label.split(',')[0]}: placed from the 5 true others")
    ax.set_title(model, fontsize=10)
    ax.set_xlabel("nearest remaining point to the true keypoint [cm]")
    ax.grid(alpha=0.3)
axes[0].set_ylabel("RMSE of the occluded keypoint [cm]")
axes[0].legend(fontsize=7, loc="upper left")
fig.suptitle("Two main cameras dropped, 136 test scans x 6 keypoints: the error sits in the holes; "
             "only a walking herd's shape model could place them", fontsize=9)
fig.tight_layout()
fig.savefig(HERE / "holes.png", dpi=110)
