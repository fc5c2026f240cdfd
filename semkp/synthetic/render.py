"""PNG of a scan for a person to look at: three orthographic views (side, top, front),
points coloured by camera id, keypoints marked and numbered (matplotlib Agg)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from semkp import io

KEYPOINT_SHORT = ("RR", "RF", "hip", "neck", "LF", "LR")


def render_scan(path: str | Path, points: np.ndarray, camera: np.ndarray,
                keypoints: np.ndarray | None = None, title: str = "",
                max_points: int = 20000) -> None:
    """Write `path` (PNG, atomic). points (n,3) m, camera (n,) ids, keypoints (m,3)."""
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    points, camera = np.asarray(points), np.asarray(camera)
    if len(points) > max_points:  # plotting speed; a fixed stride keeps it deterministic
        step = int(np.ceil(len(points) / max_points))
        points, camera = points[::step], camera[::step]
    cmap = plt.get_cmap("tab20", 20)
    colours = cmap(camera % 20)
    # (title, horizontal axis, vertical axis, depth toward the viewer) per view
    views = (("side (from -x)", 1, 2, -points[:, 0]), ("top", 0, 1, points[:, 2]),
             ("front (from -y)", 0, 2, -points[:, 1]))
    names = "xyz"
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.2), gridspec_kw=dict(width_ratios=[1.8, 1, 1]))
    for ax, (name, i, j, depth) in zip(axes, views):
        order = np.argsort(depth, kind="stable")  # far points first, near ones drawn over them
        ax.scatter(points[order, i], points[order, j], s=0.4, c=colours[order], linewidths=0)
        if keypoints is not None:
            kp = np.asarray(keypoints)
            ax.scatter(kp[:, i], kp[:, j], s=60, marker="x", c="k", linewidths=2)
            for k, p in enumerate(kp):
                ax.annotate(KEYPOINT_SHORT[k] if k < len(KEYPOINT_SHORT) else str(k),
                            (p[i], p[j]), fontsize=8, xytext=(3, 3),
                            textcoords="offset points")
        ax.set_aspect("equal")
        ax.set_title(name)
        ax.set_xlabel(f"{names[i]} [m]")
        ax.set_ylabel(f"{names[j]} [m]")
        ax.grid(alpha=0.3)
    handles = [plt.Line2D([], [], ls="", marker="o", color=cmap(c % 20), label=str(c))
               for c in np.unique(camera)]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=7,
               title="camera", title_fontsize=7, frameon=False)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    path = Path(path)
    with io.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png", metadata={"Software": None})
    plt.close(fig)
