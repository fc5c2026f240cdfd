"""Pictures a person would rather look at than read: heat maps on scans.

Matplotlib with the Agg backend (no screen needed). Views use the rig frame:
side view = y (along the animal, head at -y) against z (up); top view = y against x.
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

VIEWS = {"side (y-z)": (1, 2), "top (y-x)": (1, 0)}


def heat_figure(points: np.ndarray, target: np.ndarray, pred: np.ndarray,
                keypoints: np.ndarray, title: str = "", max_points: int = 8000):
    """Figure of target vs predicted heat on one scan.

    points (n,3) m, target and pred (n,m) heat in [0,1], keypoints (m,3) m. Colour is the
    largest heat over keypoints; crosses mark the annotated keypoints, circles the
    predicted ones (argmax of each channel).
    """
    n = points.shape[0]
    sel = np.random.default_rng(0).choice(n, min(n, max_points), replace=False)
    pred_kp = points[pred.argmax(axis=0)]
    fig, axes = plt.subplots(2, len(VIEWS), figsize=(10, 6.5), squeeze=False)
    for row, (label, heat) in enumerate((("target", target), ("predicted", pred))):
        for col, (vname, (a, b)) in enumerate(VIEWS.items()):
            ax = axes[row, col]
            h = heat[sel].max(axis=1)
            order = np.argsort(h)  # hot points drawn last, on top
            ax.scatter(points[sel][order, a], points[sel][order, b], c=h[order], s=1.5,
                       cmap="inferno", vmin=0, vmax=1, rasterized=True)
            ax.scatter(keypoints[:, a], keypoints[:, b], marker="x", c="cyan", s=40, label="annotated")
            ax.scatter(pred_kp[:, a], pred_kp[:, b], marker="o", facecolors="none",
                       edgecolors="lime", s=50, label="argmax")
            ax.set_aspect("equal")
            ax.set_title(f"{label}, {vname}", fontsize=9)
            ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7, loc="lower right")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def save_figure(fig, path) -> None:
    """Write a figure to PNG atomically and close it."""
    from semkp.io import atomic_path
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
