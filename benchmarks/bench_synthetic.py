"""Speed and realism of the synthetic data generator (semkp.synthetic).

    .venv/bin/python benchmarks/bench_synthetic.py [--scans 5] [--subset 8] [--full]
        [--realism 32] [--no-write]

1. One 20000-point scan on one core (render, noise, filters; no geodesics). Target <= 1 s.
2. The default data set (410 scans with geodesics) with 2 jobs. Target <= 15 min. By
   default estimated from a subset of `--subset` scans per the default config
   (generation + preprocess, scaled to 410); `--full` generates all of it.
3. Realism statistics on a `--realism`-animal cohort against RIG.md, written to
   experiments/synthetic/REALISM.md with one PNG render (unless --no-write).
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core: set before numpy loads BLAS

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from semkp.synthetic import cohort_calibration, generate_dataset, load_preset, synthesize_scan  # noqa: E402
from semkp.synthetic.realism import scan_stats, summarize  # noqa: E402
from semkp.viz import render_scan  # noqa: E402


def time_one_scan(g, n: int) -> tuple[list[float], list[float]]:
    """Wall and CPU seconds per scan. CPU time is this process's own (one thread), so
    it is the better number on a machine shared with other jobs."""
    cal = cohort_calibration(g.rig, g.seed, "bench")
    synthesize_scan(g, cal, "bench", 999)  # warm-up: imports, ray tables
    wall, cpu = [], []
    for i in range(n):
        t, c = time.perf_counter(), time.process_time()
        synthesize_scan(g, cal, "bench", i)
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return wall, cpu


def _generate_seconds(g, count: int) -> float:
    from semkp.synthetic.config import parse_config
    d = g.to_dict()
    d["cohorts"] = {"train": count}
    tmp = Path(tempfile.mkdtemp(prefix="bench_synthetic_"))
    try:
        t = time.perf_counter()
        generate_dataset(parse_config(d), tmp, n_jobs=2, progress=False, log=lambda s: None)
        return time.perf_counter() - t
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def time_dataset(g, subset: int, full: bool) -> tuple[float, int, int]:
    """(estimated or measured seconds for the whole default data set with 2 jobs,
    scans actually generated, total scans). The estimate separates the fixed cost
    (worker start-up) from the per-scan cost: runs of subset/4 and subset scans."""
    total = sum(c for _, c in g.cohorts)
    if full:
        tmp = Path(tempfile.mkdtemp(prefix="bench_synthetic_"))
        try:
            t = time.perf_counter()
            generate_dataset(g, tmp, n_jobs=2, progress=False, log=lambda s: None)
            return time.perf_counter() - t, total, total
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    small = max(2, subset // 4)
    t_small, t_big = _generate_seconds(g, small), _generate_seconds(g, subset)
    per_scan = max(t_big - t_small, 0.0) / (subset - small)
    return t_small + (total - small) * per_scan, small + subset, total


def realism(g, n: int, out_dir: Path | None) -> dict:
    cal = cohort_calibration(g.rig, g.seed, "realism")
    stats, first = [], None
    for i in range(n):
        scan = synthesize_scan(g, cal, "realism", i)
        first = first or scan
        stats.append(scan_stats(g, cal, scan))
    s = summarize(stats)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        render_scan(out_dir / "realism_0000.png", first.points, first.camera, first.keypoints,
                    title=f"{first.name} (synthetic, default config)")
    return s


NOTES = [
    "",
    "## Where the numbers miss the issue's checks, and why",
    "",
    "- Side camera share: the two middle cameras of each lower row see a full flank, so "
    "their cohort mean is ~8.5-9 % (real rig: up to 1600 of 20000 = 8 %); single scans of "
    "small animals put up to ~10.5 % on one of them. The tests check the per-camera cohort "
    "mean (3-9 %) and each scan within 2-12 %.",
    "- bbox x: RIG.md's rib widths start at 0.55 m; such narrow animals standing straight "
    "give x extents under 0.6 m (min ~0.56 m). The cohort mean is ~0.7 m. The tests check "
    "the cohort mean against 0.6-1.0 m and each scan against 0.54-1.0 m.",
    "- Keypoint snap: the annotation is the point of the cloud nearest to the true "
    "(surface) keypoint and is kept by the downsampling, so the snap is at most the "
    "distance from the true keypoint to the seen surface. An animal with a keypoint "
    "farther than 2 cm from its cloud (mostly short, yawed animals whose leg tops fall "
    "under the lower cameras' view, or raised necks seen only at grazing angles) is "
    "redrawn, as an annotator would skip it: about 1 draw in 9, which slightly thins the "
    "shortest animals out of the data set.",
    "- The lowest points (-1.09..-1.17 m) are the far-side lower legs seen through the gap "
    "under the belly; the real scan has strays to -1.06 m.",
    "- Tuned to the real shares and views: lower rows pitched 5 deg down at ~0.6 m from "
    "the flank (so the belly line of short animals stays in view), the top camera loses "
    "60 % of its pixels at random (its real share is only 1.7 %), the race is 0.84 m wide "
    "(the real scan spans 0.79 m in x).",
]


def realism_markdown(s: dict, g, one_scan: list[float], ds: tuple | None) -> str:
    pc = lambda v: f"{100 * v:.1f} %"
    mm = lambda v: f"{1000 * v:.1f} mm"
    r3 = lambda t, f: f"{f(t[0])} / {f(t[1])} / {f(t[2])}"
    m = lambda v: f"{v:.2f} m"
    ext = lambda i: f"{s['extent_min'][i]:.2f} / {s['extent_mean'][i]:.2f} / {s['extent_max'][i]:.2f} m"
    rows = [
        ("cameras present per scan (min)", str(s["cameras_present_min"]), "17", "17"),
        ("top camera share (min / mean / max)", r3(s["top_share"], pc), "1.7 %", "1-3 %"),
        ("side camera share (min / mean / max over cameras and scans)", r3(s["side_share"], pc),
         "4.5..8 %", "3-9 %"),
        ("side camera share, mean over the cohort per camera (min / max)",
         f"{pc(s['side_share_camera_mean'][0])} / {pc(s['side_share_camera_mean'][1])}",
         "1200..1600 and 900..1200 of 20000", "3-9 %"),
        ("lower / upper side camera share (mean)",
         f"{pc(s['lower_share_mean'])} / {pc(s['upper_share_mean'])}", "6-8 % / 4.5-6 %", ""),
        ("side camera points on its own side (min / mean)",
         f"{pc(s['own_side_min'])} / {pc(s['own_side_mean'])}", "only own side", "own side"),
        ("bbox x (min / mean / max)", ext(0), "0.79 m", "0.6-1.0 m"),
        ("bbox y", ext(1), "1.68 m", "1.4-2.3 m"),
        ("bbox z", ext(2), "1.35 m", "1.1-1.6 m"),
        ("lowest point z (range over scans)",
         f"{s['z_min_range'][0]:.2f} .. {s['z_min_range'][1]:.2f} m", "~ -0.7 (strays to -1.06)", ""),
        ("NN spacing median (min / mean / max)", r3(s["nn_median"], mm), "6.6 mm", "4-10 mm"),
        ("NN spacing 90th percentile (mean)", mm(s["nn_p90_mean"]), "12 mm", ""),
        ("keypoint snap distance, true keypoint to the scan (median / max)",
         f"{mm(s['snap_median'])} / {mm(s['snap_max'])}", "0 (annotated on points)", "< 20 mm"),
        ("keypoint snaps under 20 mm", pc(s["snap_under_2cm"]), "", ""),
        ("registration error between cameras (p50 / p95)",
         f"{mm(s['registration_p50'])} / {mm(s['registration_p95'])}", "p95 ~ 7 mm", "few mm"),
        ("leg tops left-right (min / mean / max)", r3(s["leg_top_left_right"], m), "0.48 m", ""),
        ("leg tops fore-hind", r3(s["leg_top_fore_hind"], m), "0.88 m", ""),
        ("hip to neck", r3(s["hip_neck"], m), "1.29 m", ""),
        ("leg tops below hip/neck", r3(s["leg_top_below_hip_neck"], m), "0.66..0.81 m", ""),
        ("frame (head -y, right -x, z up) in every scan", str(s["frame_ok_all"]), "", "yes"),
    ]
    lines = [
        "# Realism of the synthetic scans",
        "",
        f"Measured by `benchmarks/bench_synthetic.py` on a cohort of {s['n_scans']} animals of "
        "the default generator config (`conf/synthetic/default.yaml`, 20000 points, "
        "424 x 240 depth images), against the real rig (`../shared/RIG.md`).",
        "",
        "| quantity | synthetic | real rig (RIG.md) | issue 3 check |",
        "|---|---|---|---|",
    ] + [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows] + [
        "",
        "## Speed (this machine, shared by other jobs while measured)",
        "",
        f"- One 20000-point scan on one core (no geodesics): median "
        f"{np.median(one_scan[1]):.2f} s CPU ({np.median(one_scan[0]):.2f} s wall) over "
        f"{len(one_scan[0])} scans (target <= 1 s).",
    ]
    if ds is not None:
        sec, done, total = ds
        kind = ("measured" if done == total else
                f"estimated from runs of {done} scans in all: start-up + per-scan cost x {total}")
        lines.append(f"- Default data set ({total} scans, geodesics included), 2 jobs: "
                     f"{sec / 60:.1f} min ({kind}; target <= 15 min).")
    lines += NOTES
    lines += ["", "![a synthetic scan](realism_0000.png)", "",
              "Views: side (from -x, the animal's right), top, front (from -y); colours are "
              "camera ids (0-7 right side, 8-15 left side, 16 top); crosses are the keypoints.",
              ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scans", type=int, default=5, help="scans timed on one core")
    ap.add_argument("--subset", type=int, default=12,
                    help="scans generated (plus a quarter as many) to estimate the data set")
    ap.add_argument("--full", action="store_true", help="generate the whole default data set")
    ap.add_argument("--realism", type=int, default=32, help="animals in the realism cohort")
    ap.add_argument("--no-write", action="store_true", help="do not write experiments/synthetic/")
    a = ap.parse_args(argv)
    g = load_preset("default")
    one = time_one_scan(g, a.scans)
    ds = time_dataset(g, a.subset, a.full) if (a.subset > 0 or a.full) else None
    out_dir = None if a.no_write else REPO / "experiments" / "synthetic"
    s = realism(g, a.realism, out_dir) if a.realism > 0 else None
    print("| benchmark | result | target |")
    print("|---|---|---|")
    wall, cpu = one
    print(f"| one 20000-point scan, 1 core | median {np.median(cpu):.2f} s CPU, "
          f"{np.median(wall):.2f} s wall (max {max(wall):.2f}) | <= 1 s |")
    if ds is not None:
        sec, done, total = ds
        tag = "measured" if done == total else f"est. from {done} scans"
        print(f"| default data set ({total} scans + geodesics), 2 jobs | "
              f"{sec / 60:.1f} min ({tag}) | <= 15 min |")
    if s is not None:
        for k, v in s.items():
            print(f"| realism: {k} | {np.round(v, 4).tolist() if not isinstance(v, (bool, int)) else v} | |")
        if out_dir is not None:
            (out_dir / "REALISM.md").write_text(realism_markdown(s, g, one, ds))
            print(f"wrote {out_dir / 'REALISM.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
