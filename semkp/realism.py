"""`python -m semkp.realism input=DIR [reference=DIR]`: how a folder of scans covers
the animal, beside another folder.

Per folder (the original layout: DIR/clouds/NAME.ply with camera labels and
DIR/annotations/NAME.csv), the statistics of semkp.scan_stats for every scan, then a
table of cohort means with the per-scan range beside them, written as markdown and
JSON, and a PNG of the per-scan distributions of both folders. A user with another rig
measures their real scans and a synthetic preset with it, and tunes the generator
until the columns agree. A scan that cannot be read is reported on one line and left
out; the exit status is then 1.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from semkp import io
from semkp.cameras import CameraLayout
from semkp.errors import SemkpError
from semkp.scan import KeypointSchema
from semkp.scan_stats import scan_stats, summarize

#: (key, label, unit): the rows of the table, in order. Units: "cm", "%", "mm", "m".
ROWS = [
    ("legtop_minus_p1z", "mean leg-top height minus the 1st percentile of z", "cm"),
    ("below_legtops", "points more than 10 cm below the mean leg-top height", "%"),
    ("below_low_z", "points below z = -0.75 m", "%"),
    ("ahead_of_neck", "points more than 20 cm ahead of the neck (along -y)", "%"),
    ("behind_hip", "points more than 20 cm behind the hip (along +y)", "%"),
    ("own_side", "side cameras' points on their camera's side of the animal's midline", "%"),
    ("lower_z_min", "lowest z seen by the lower side cameras", "m"),
    ("lower_z_max", "highest z seen by the lower side cameras", "m"),
    ("far_glimpses", "lower rows' points below z -0.75 m past the midline (count)", ""),
    ("below_deep", "points below z -0.9 m (count)", ""),
    ("top_share", "top camera share of the points", "%"),
    ("upper_share", "upper side camera share (per camera)", "%"),
    ("lower_share", "lower side camera share (per camera)", "%"),
    ("cameras", "cameras present", ""),
    ("nn_median", "nearest-neighbour spacing, median", "mm"),
    ("nn_p90", "nearest-neighbour spacing, 90th percentile", "mm"),
    ("extent_x", "bounding box x", "m"),
    ("extent_y", "bounding box y", "m"),
    ("extent_z", "bounding box z", "m"),
    ("z_min", "lowest point z", "m"),
    ("leg_left_right", "leg tops left-right", "m"),
    ("leg_fore_hind", "leg tops fore-hind", "m"),
    ("hip_neck", "hip to neck", "m"),
    ("legs_below_hip_neck", "leg tops below hip/neck", "m"),
]
_SCALE = {"cm": 100.0, "%": 100.0, "mm": 1000.0, "m": 1.0, "": 1.0}


def folder_stats(folder: str | Path, schema: KeypointSchema, layout: CameraLayout,
                 limit: int | None = None, log=None) -> tuple[list[dict], list[str]]:
    """Per-scan statistics of DIR/clouds/*.ply with DIR/annotations/*.csv; and the
    one-line reasons of the scans that failed (a bad file, no annotation)."""
    folder = Path(folder)
    clouds = sorted((folder / io.CLOUDS).glob("*.ply"))
    if not clouds:
        raise SemkpError("no scans: expected DIR/clouds/*.ply (the original layout)", folder)
    stats, failed = [], []
    for ply in clouds[:limit] if limit else clouds:
        try:
            csv = folder / io.ANNOTATIONS / f"{ply.stem}.csv"
            if not csv.is_file():
                raise SemkpError("no annotation", csv)
            cloud = io.read_ply(ply)
            kp = io.read_annotations(csv, schema.m)
            cam = cloud.get("camera")
            if cam is None:
                raise SemkpError("no camera labels (vertex property 'label')", ply)
            s = scan_stats(cloud["points"], cam, kp, schema, layout)
            ext = s.pop("extent")
            s.update(extent_x=ext[0], extent_y=ext[1], extent_z=ext[2])
            stats.append(s)
        except SemkpError as e:
            failed.append(str(e))
            if log:
                log(f"FAILED {e}")
    return stats, failed


def _cell(summary: dict, key: str, unit: str) -> str:
    if key not in summary:
        return "-"
    v, f = summary[key], _SCALE[unit]
    fmt = "{:.0f}" if unit == "" else ("{:.2f}" if unit in ("m", "%") else "{:.1f}")
    return (f"{fmt.format(v['mean'] * f)} ({fmt.format(v['min'] * f)}..{fmt.format(v['max'] * f)})"
            + (f" {unit}" if unit else ""))


def markdown(columns: list[tuple[str, dict]]) -> str:
    """The side-by-side table: per column (label, summary) the cohort mean (per-scan
    min..max)."""
    head = "| quantity | " + " | ".join(f"{name} ({s['n_scans']} scans)" for name, s in columns) + " |"
    lines = [head, "|---|" + "---|" * len(columns)]
    for key, label, unit in ROWS:
        lines.append(f"| {label} | " + " | ".join(_cell(s, key, unit) for _, s in columns) + " |")
    return "\n".join(lines) + "\n"


def plot(path: Path, columns: list[tuple[str, list[dict]]]) -> None:
    """A grid of per-scan distributions (one panel per row of the table), folders
    overlaid."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [r for r in ROWS if r[0] != "cameras"]
    ncol = 4
    nrow = int(np.ceil(len(keys) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4 * ncol, 2.6 * nrow), constrained_layout=True)
    for ax, (key, label, unit) in zip(axes.flat, keys):
        vals = [np.array([s[key] for s in st if np.isfinite(s[key])]) * _SCALE[unit]
                for _, st in columns]
        allv = np.concatenate(vals) if vals else np.zeros(0)
        if allv.size:
            lo, hi = float(allv.min()), float(allv.max())
            bins = np.linspace(lo, hi if hi > lo else lo + 1e-6, 25)
            for (name, _), v in zip(columns, vals):
                if len(v) == 1:
                    ax.axvline(v[0], lw=2, label=name, color="k")
                else:
                    ax.hist(v, bins=bins, alpha=0.55, label=name)
        ax.set_title(label, fontsize=8)
        ax.set_xlabel(unit, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    with io.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)


def main(cfg) -> int:
    log = lambda s: print(s, file=sys.stderr)
    try:
        if cfg.input is None:
            raise SemkpError("input=DIR is required (a folder with clouds/ and annotations/)")
        schema = KeypointSchema.from_config(cfg.keypoints)
        layout = CameraLayout.from_config(cfg.cameras)
        folders = [(cfg.label or Path(cfg.input).name, Path(cfg.input))]
        if cfg.reference is not None:
            folders.append((cfg.reference_label or Path(cfg.reference).name, Path(cfg.reference)))
        per_scan, failed = [], []
        for name, folder in folders:
            st, bad = folder_stats(folder, schema, layout, cfg.limit, log)
            if not st:
                raise SemkpError("no readable scan", folder)
            per_scan.append((name, st))
            failed += bad
        summaries = [(name, summarize(st)) for name, st in per_scan]
        out = Path(cfg.out) if cfg.out else Path(cfg.input) / "realism"
        out.mkdir(parents=True, exist_ok=True)
        text = markdown(summaries)
        with io.atomic_path(out / "realism.md") as tmp:
            tmp.write_text(text)
        with io.atomic_path(out / "realism.json") as tmp:
            tmp.write_text(json.dumps({n: s for n, s in summaries}, indent=1))
        plot(out / "realism.png", per_scan)
    except SemkpError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(text)
    print(f"written: {out}/realism.md, realism.json, realism.png", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    from semkp.cli import hydra_entry
    hydra_entry("realism", main)
