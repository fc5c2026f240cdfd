"""Pictures a person would rather look at than read: heat maps on scans.

Matplotlib with the Agg backend (no screen needed). Views use the rig frame:
side view = y (along the animal, head at -y) against z (up); top view = y against x;
front view (RIG_VIEWS only) = x against z.

Shared helpers (predict, evaluate, report; synthesize and train can move onto them):
  keypoint_palette, heat_colors     one colour per keypoint, blended from grey by heat
  draw_views, prediction_figure     the three fixed rig views, manual vs predicted
  error_confidence_figure           keypoint error against confidence
  figure_png, save_figure           PNG bytes / atomic PNG file
  write_colored_ply, marker_points  coloured binary PLY with keypoint markers
  add_tensorboard_cloud             3-D cloud in TensorBoard's mesh plugin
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


# ----------------------------------------------------------------------------- rig views
# Shared by predict, evaluate and report. (title, horizontal axis, vertical axis, axis
# toward the viewer, its sign): points farther from the viewer are drawn first.
RIG_VIEWS = (
    ("side (y-z, from -x)", 1, 2, 0, -1.0),
    ("top (y-x, from +z)", 1, 0, 2, 1.0),
    ("front (x-z, from -y)", 0, 2, 1, -1.0),
)
_AXES = "xyz"
#: Light grey of points with no heat.
BACKGROUND = (0.78, 0.78, 0.78)


def keypoint_palette(m: int) -> np.ndarray:
    """(m, 3) RGB in [0, 1], one distinct colour per keypoint (tab10, then tab20)."""
    base = plt.get_cmap("tab10").colors if m <= 10 else plt.get_cmap("tab20").colors
    return np.array([base[j % len(base)] for j in range(m)], dtype=np.float64)


def heat_colors(heat: np.ndarray, palette: np.ndarray | None = None,
                background=BACKGROUND) -> np.ndarray:
    """(n, m) heat -> (n, 3) RGB in [0, 1]: each point takes the colour of its hottest
    keypoint, blended from the background by that heat (the paper's figures)."""
    heat = np.clip(np.asarray(heat, dtype=np.float64), 0.0, 1.0)
    palette = keypoint_palette(heat.shape[1]) if palette is None else np.asarray(palette)
    j = heat.argmax(axis=1)
    h = heat[np.arange(heat.shape[0]), j][:, None]
    return (1.0 - h) * np.asarray(background)[None] + h * palette[j]


def _thin(n: int, max_points: int) -> np.ndarray:
    """Rows to plot: all, or a fixed stride (deterministic) when there are too many."""
    return np.arange(0, n, int(np.ceil(n / max_points))) if n > max_points else np.arange(n)


def draw_views(axes, points: np.ndarray, colors: np.ndarray, markers=(), names=None,
               max_points: int = 20000, point_size: float | None = None) -> None:
    """Draw a cloud in the fixed rig views (RIG_VIEWS) on 3 matplotlib axes.

    points (n, 3) m, colors (n, 3|4). markers: iterable of (keypoints (m, 3), style dict
    for `scatter`, label); names (m,) labels the first marker set's keypoints.
    """
    sel = _thin(len(points), max_points)
    p, c = np.asarray(points)[sel], np.asarray(colors)[sel]
    if point_size is None:  # sparse clouds get bigger dots, dense ones stay readable
        point_size = float(np.clip(8000.0 / max(len(p), 1), 0.5, 4.0))
    for ax, (title, a, b, d, sign) in zip(axes, RIG_VIEWS):
        order = np.argsort(sign * p[:, d], kind="stable")
        ax.scatter(p[order, a], p[order, b], c=c[order], s=point_size, linewidths=0,
                   rasterized=True)
        for k, (kp, style, label) in enumerate(markers):
            kp = np.asarray(kp)
            ax.scatter(kp[:, a], kp[:, b], label=label, **style)
            if k == 0 and names is not None:
                for j, q in enumerate(kp):
                    ax.annotate(str(names[j]), (q[a], q[b]), fontsize=6, xytext=(3, 3),
                                textcoords="offset points")
        ax.set_aspect("equal")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(f"{_AXES[a]} [m]", fontsize=8)
        ax.set_ylabel(f"{_AXES[b]} [m]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)


PREDICTED_STYLE = dict(marker="o", facecolors="none", edgecolors="k", s=70, linewidths=2.0)
MANUAL_STYLE = dict(marker="x", c="k", s=45, linewidths=1.5)


def _legend(fig, names, palette, extra=()):
    handles = [plt.Line2D([], [], ls="", marker="o", color=palette[j], label=str(n))
               for j, n in enumerate(names)]
    handles += [plt.Line2D([], [], ls="", label=label, markerfacecolor="none", markeredgecolor="k",
                           color="k", marker=mk) for label, mk in extra]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=7, frameon=False)


def prediction_figure(points: np.ndarray, heat: np.ndarray, predicted: np.ndarray,
                      names, manual: np.ndarray | None = None,
                      confidence: np.ndarray | None = None, title: str = "",
                      max_points: int = 20000):
    """Three rig views of one scan coloured by predicted heat (heat_colors), predicted
    keypoints as circles, manual ones (if given) as crosses. points (n,3) m, heat (n,m),
    predicted / manual (m,3) m, confidence (m,) labels the keypoints."""
    m = heat.shape[1]
    palette = keypoint_palette(m)
    labels = list(names) if confidence is None else [
        f"{n} {c:.2f}" for n, c in zip(names, np.asarray(confidence).tolist())]
    markers = [(predicted, {**PREDICTED_STYLE, "edgecolors": palette}, "predicted")]
    extra = [("predicted", "o")]
    if manual is not None:
        markers.append((manual, {**MANUAL_STYLE, "c": palette}, "manual"))
        extra.append(("manual", "x"))
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.0), gridspec_kw=dict(width_ratios=[1.8, 1.8, 1]))
    draw_views(axes, points, heat_colors(heat, palette), markers, labels, max_points)
    _legend(fig, names, palette, extra)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return fig


def error_confidence_figure(confidence: np.ndarray, error_cm: np.ndarray, names,
                            title: str = ""):
    """Scatter of keypoint error (cm, log scale) against confidence, one colour per
    keypoint. confidence, error_cm (S, m)."""
    confidence, error_cm = np.asarray(confidence), np.asarray(error_cm)
    palette = keypoint_palette(confidence.shape[1])
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for j, name in enumerate(names):
        ax.scatter(confidence[:, j], np.maximum(error_cm[:, j], 0.05), s=14, color=palette[j],
                   label=str(name), alpha=0.8, linewidths=0)
    ax.set_yscale("log")
    ax.set_xlabel("confidence (peak predicted heat)")
    ax.set_ylabel("keypoint error [cm] (log; 0 drawn at 0.05)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def figure_png(fig, dpi: int = 90) -> bytes:
    """A figure as PNG bytes (closed afterwards): render before any file is written."""
    import io as _io
    buf = _io.BytesIO()
    fig.savefig(buf, dpi=dpi, format="png", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def write_colored_ply(path, points: np.ndarray, colors: np.ndarray,
                      extra: dict | None = None) -> None:
    """Binary little-endian PLY (atomic): x, y, z float, red, green, blue uchar, then
    `extra` {name: (n,) int array} as int properties. colors (n, 3) in [0, 1] or uint8.
    Readable by semkp.io.read_ply (extra properties are ignored there)."""
    from semkp.io import atomic_path
    points = np.asarray(points)
    colors = np.asarray(colors)
    if colors.dtype != np.uint8:
        colors = np.clip(np.round(colors * 255.0), 0, 255).astype(np.uint8)
    extra = extra or {}
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"),
              ("blue", "u1")] + [(k, "<i4") for k in extra]
    arr = np.empty(points.shape[0], dtype=np.dtype(fields))
    for i, k in enumerate("xyz"):
        arr[k] = points[:, i]
    for i, k in enumerate(("red", "green", "blue")):
        arr[k] = colors[:, i]
    for k, v in extra.items():
        arr[k] = np.asarray(v)
    ply_type = {"<f4": "float", "u1": "uchar", "<i4": "int"}
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {points.shape[0]}"]
    header += [f"property {ply_type[dt]} {k}" for k, dt in fields] + ["end_header"]
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        f.write(arr.tobytes())


def marker_points(centres: np.ndarray, radius: float = 0.012, k: int = 42) -> np.ndarray:
    """(m, 3) centres -> (m * k, 3) points on small spheres around them (Fibonacci
    lattice), so a keypoint shows as a blob in a point-cloud viewer."""
    i = np.arange(k) + 0.5
    phi = np.arccos(1 - 2 * i / k)
    theta = np.pi * (1 + 5 ** 0.5) * i
    sphere = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)
    return (np.asarray(centres)[:, None, :] + radius * sphere[None]).reshape(-1, 3)


def add_tensorboard_cloud(writer, tag: str, points: np.ndarray, heat: np.ndarray,
                          step: int = 0, max_points: int = 20000) -> None:
    """Log a cloud coloured by heat (heat_colors) to TensorBoard's mesh plugin (3-D,
    rotatable in the MESHES tab; works with tensorboard 2.22). writer: a
    torch.utils.tensorboard SummaryWriter (a Lightning TensorBoardLogger's `.experiment`).
    points (n, 3) m, heat (n, m)."""
    import torch
    sel = _thin(len(points), max_points)
    rgb = np.clip(np.round(heat_colors(np.asarray(heat)[sel]) * 255), 0, 255).astype(np.uint8)
    writer.add_mesh(tag, vertices=torch.as_tensor(np.asarray(points)[sel], dtype=torch.float32)[None],
                    colors=torch.from_numpy(rgb)[None], global_step=step)


#: Short keypoint labels of the cattle schema, for the dense scan renders.
KEYPOINT_SHORT = ("RR", "RF", "hip", "neck", "LF", "LR")


def scan_figure(points: np.ndarray, camera: np.ndarray, keypoints: np.ndarray | None = None,
                title: str = "", names=KEYPOINT_SHORT, max_points: int = 20000):
    """Three rig views of a scan coloured by camera id (tab20), keypoints as labelled
    crosses: what `semkp.synthesize render=true` writes. points (n,3) m, camera (n,),
    keypoints (m,3) m."""
    camera = np.asarray(camera)
    cmap = plt.get_cmap("tab20", 20)
    markers = [] if keypoints is None else [(keypoints, MANUAL_STYLE, "keypoints")]
    labels = None if keypoints is None else [
        names[k] if k < len(names) else str(k) for k in range(len(keypoints))]
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.2), gridspec_kw=dict(width_ratios=[1.8, 1.8, 1]))
    draw_views(axes, points, cmap(camera % 20), markers, labels, max_points, point_size=0.4)
    handles = [plt.Line2D([], [], ls="", marker="o", color=cmap(c % 20), label=str(c))
               for c in np.unique(camera)]
    fig.legend(handles=handles, loc="lower center", ncol=max(len(handles), 1), fontsize=7,
               title="camera", title_fontsize=7, frameon=False)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return fig


def render_scan(path, points: np.ndarray, camera: np.ndarray,
                keypoints: np.ndarray | None = None, title: str = "",
                max_points: int = 20000) -> None:
    """Write scan_figure(...) to `path` as PNG, atomically and byte-reproducibly (no
    software/date metadata, fixed-stride thinning)."""
    from semkp.io import atomic_path
    png = figure_png(scan_figure(points, camera, keypoints, title, max_points=max_points))
    with atomic_path(path) as tmp:
        tmp.write_bytes(png)
