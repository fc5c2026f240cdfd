"""The four collections of 2026-12-24 (stride_long and the compound ones): refined against the
shape decoder, per recipe, mean over its three seeds (bars) and each seed (dots), in cm.

    python experiments/transfer/plot_compound.py    # -> experiments/transfer/v5_compound/compound.png
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from semkp.viz import figure_png, plt

HERE = Path(__file__).resolve().parent
RUN = HERE / "v5_compound"
RECIPES = {"PointNet++ recipe": ["pointnet2_make_train_v5_s42", "pointnet2_all_s1", "pointnet2_all_s3"],
           "KPConv recipe": ["kpconv_all_occlusion_s42", "kpconv_all_occlusion_s1", "kpconv_occblend_s3"]}
COLOURS = {"PointNet++ recipe": "C0", "KPConv recipe": "C3"}


def main() -> None:
    res = json.loads((RUN / "transfer.json").read_text())
    factors = [f["name"] for f in res["factors"]]
    fig, ax = plt.subplots(figsize=(9, 4.2), layout="constrained")
    x = np.arange(len(factors))
    w = 0.2
    slot = 0
    for recipe, labels in RECIPES.items():
        for method, alpha in (("refined", 0.35), ("shape", 1.0)):
            vals = np.array([[res["scores"][lab][f][method]["rmse_cm"] for f in factors] for lab in labels])
            pos = x + (slot - 1.5) * w
            ax.bar(pos, vals.mean(0), w, color=COLOURS[recipe], alpha=alpha,
                   label=f"{recipe}, {'decoder' if method == 'shape' else 'refined'}")
            ax.plot(np.repeat(pos[None], len(labels), 0).ravel(), vals.ravel(), "k.", ms=3)
            slot += 1
    ax.set_xticks(x)
    ax.set_xticklabels(factors, fontsize=9)
    ax.set_ylabel("keypoint RMSE (cm), 24 scans")
    ax.set_title("Refined against the decoder on the compound collections (bars: mean of 3 seeds; dots: seeds)")
    ax.legend(fontsize=8, ncol=2, loc="upper left")
    (RUN / "compound.png").write_bytes(figure_png(fig, dpi=100))


if __name__ == "__main__":
    main()
