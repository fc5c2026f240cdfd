"""Speed and realism of the synthetic data generator (semkp.synthetic).

    .venv/bin/python benchmarks/bench_synthetic.py [--scans 5] [--subset 8] [--full]
        [--realism 32] [--no-write]

1. One 20000-point scan on one core (render, noise, filters; no geodesics). Target <= 1 s.
2. The default data set (410 scans with geodesics) with 2 jobs. Target <= 15 min. By
   default estimated from a subset of `--subset` scans per the default config
   (generation + preprocess, scaled to 410); `--full` generates all of it.
3. Realism statistics on a `--realism`-animal cohort against docs/RIG.md, written to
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

from semkp.synthetic import draw_collection, generate_dataset, load_preset, synthesize_scan  # noqa: E402
from semkp.synthetic.realism import scan_stats, summarize  # noqa: E402
from semkp.viz import render_scan  # noqa: E402


def time_one_scan(g, n: int) -> tuple[list[float], list[float]]:
    """Wall and CPU seconds per scan. CPU time is this process's own (one thread), so
    it is the better number on a machine shared with other jobs."""
    cal = draw_collection(g, "bench")
    synthesize_scan(g, cal, 999)  # warm-up: imports, ray tables
    wall, cpu = [], []
    for i in range(n):
        t, c = time.perf_counter(), time.process_time()
        synthesize_scan(g, cal, i)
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


def realism(g, n: int, out_dir: Path | None, cohort: str = "test") -> dict:
    """Statistics of the first n scans of `cohort` of the default data set (the test
    collection: another rig build than the training one)."""
    from joblib import Parallel, delayed
    coll = draw_collection(g, cohort)
    scans = Parallel(n_jobs=2)(delayed(synthesize_scan)(g, coll, i) for i in range(n))
    stats = [scan_stats(coll, sc) for sc in scans]
    s = summarize(stats)
    s["scans_with_deep"] = int(sum(st.common["below_deep"] > 0 for st in stats))
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        first = scans[0]
        render_scan(out_dir / "realism_0000.png", first.points, first.camera, first.keypoints,
                    title=f"{first.name} (synthetic, default config)")
    return s


#: (key, label, unit, the real scan's value, the done-when bound of the cohort mean)
TABLE = [
    ("legtop_minus_p1z", "mean leg-top height minus the 1st percentile of z", "cm", "5.4 cm", "3..9 cm"),
    ("below_legtops", "points more than 10 cm below the mean leg-top height", "%", "0.4 %", "0.2..1 %"),
    ("below_low_z", "points below z = -0.75 m", "%", "0.1 %", ""),
    ("ahead_of_neck", "points more than 20 cm ahead of the neck keypoint", "%", "0.0 %", "<= 0.3 %"),
    ("behind_hip", "points more than 20 cm behind the hip keypoint", "%", "0.1 %", "<= 0.5 %"),
    ("own_side", "side cameras' points on their camera's side of the animal's midline", "%", "99.5 %", ">= 99 %"),
    ("lower_z_min", "lowest z seen by the lower side cameras", "m", "-0.69 m", ""),
    ("lower_z_max", "highest z seen by the lower side cameras", "m", "-0.06 m", ""),
    ("far_glimpses", "lower rows' points below z -0.75 m past the midline, per scan", "",
     "28 (of the 29 below -0.75)", ""),
    ("below_deep", "points below z -0.9 m, per scan", "", "a few (lowest -1.04 m)", ""),
    ("z_min", "lowest point z", "m", "-1.06 m (strays)", ""),
    ("top_share", "top camera share", "%", "1.7 %", "1-3 %"),
    ("upper_share", "upper side camera share, per camera", "%", "4.5..6 %", ""),
    ("lower_share", "lower side camera share, per camera", "%", "6..8 %", ""),
    ("cameras", "cameras present", "", "17", ""),
    ("nn_median", "nearest-neighbour spacing, median", "mm", "6.6 mm", "4-10 mm"),
    ("nn_p90", "nearest-neighbour spacing, 90th percentile", "mm", "12 mm", ""),
    ("extent_x", "bounding box x", "m", "0.79 m", ""),
    ("extent_y", "bounding box y", "m", "1.68 m", ""),
    ("extent_z", "bounding box z", "m", "1.35 m", ""),
    ("leg_left_right", "leg tops left-right", "m", "0.48 m", ""),
    ("leg_fore_hind", "leg tops fore-hind", "m", "0.88 m", ""),
    ("hip_neck", "hip to neck", "m", "1.29 m", ""),
    ("legs_below_hip_neck", "leg tops below hip/neck", "m", "0.66..0.81 m", ""),
]


NOTES = [
    "",
    "## How the coverage comes about (the mechanisms, not cuts at keypoints)",
    "",
    "- The cloud ends a few cm below the leg tops because the lower rows look level "
    "(pitch 0) from z -0.33 and 0.6 m off the flank: the bottom of their 58-degree view "
    "reaches z -0.68 on the flank and about -0.8 on the legs, which stand further in. "
    "Animals differ in height (hip 1.14..1.45 m), so where the cloud ends relative to "
    "the leg tops varies from scan to scan (the per-scan range). The crew sets the "
    "lower rows for the herd at hand: each collection's lower rows follow its herd's "
    "mean leg-top height (hip height x withers ratio - chest depth; "
    "collection.lower_z_follow), then its build moves them by a cm or two more. "
    "(Generator v2 kept them at one height: the training collection's herd, drawn "
    "with leg tops 8 cm higher, then showed 10.6 cm of leg.)",
    "- Each side camera keeps only its own side of the race: its front end drops depth "
    "beyond a depth along its calibrated optical axis (a depth threshold filter, as set "
    "when the rig is built): the plane square to the axis where the axis meets the race's "
    "centre plane. For the upper rows (25 degrees down, crossing the centre plane near "
    "z 0) that plane leans: above z 0 it lies past the centre, by z tan 25 degrees (about "
    "12 cm at z 0.25: the top of the back, a raised head), below z 0 short of it. For the "
    "level lower rows it lies 15 cm past the centre "
    "plane (rig.depth_clamp_margin, generator v4): on the real scan 28 of the 29 points "
    "below z -0.75 m are the inner faces of the far-side front legs under the brisket, "
    "seen by the lower rows (docs/RIG.md), so the real threshold reaches past the centre.",
    "- The head and the far rump are outside the background crop along the race "
    "(rig.box_y -0.50..1.18 m, the real clouds' span). Each collection moves both ends "
    "by 2 cm (sd) and, since v4, each scan by 6 cm more (collection.scan_box_y), so the "
    "cloud's length along the race varies from scan to scan as the real ones do.",
    "- Strays: flying pixels trail up to 0.6 m behind depth edges along the view ray "
    "(belly and leg silhouettes against the far side), and what survives ROR/SOR stays.",
    "- Below z -0.9 m: with the lower rows' threshold at the centre plane (v3) a level "
    "lower-row camera at z -0.33 could not return a point below -0.33 - 0.93 tan(29 deg) "
    "= -0.85 m. With 15 cm past it (v4) the far-side legs under the brisket come through, "
    "down to -0.93 m here (the real scan: -1.04). The price is in the own-side share: "
    "the same opening lets the far side's brisket and belly through. Of the 1.45 % of "
    "side-camera points past the midline (about 290 a scan; the real scan: 0.5 %), about "
    "half are the lower rows' (brisket, belly, far legs) and half the upper rows' (the "
    "top of the back past the spine, the head and rump ends); v3, without the opening, "
    "had 99.27 %. The lower rows also bring about twice the real scan's points below "
    "-0.75 m (54 a scan against 28). A threshold past the centre for the lower rows only, deep enough for "
    "strays below -0.9 m and shallow enough for >= 99 % own-side, was not found: "
    "12 cm gave -0.87 m and 98.7 %, 15 cm -0.89..-0.93 m and 98.6 % (32 + 32 scans).",
]


#: The findings kept with the table (rewritten with it): the current generator's section,
#: then how the earlier ones got here.
EXTRA_NOTES = [
    '',
    '',
    '## Generator v5 (the default since 2026-12-22): the neck bends at its base',
    '',
    'The neck keypoint is annotated at the base of the neck (docs/RIG.md), and the neck now',
    'bends there (`animal.neck_base_arc` 0.24, `docs/data.md`; picture: `neck_base.png`,',
    '`python experiments/synthetic/neck_base.py`). Over the training collection (274 scans,',
    '`axis_stats` of the annotations along the body axis) the neck keypoint lies 24.5 +- 4.6',
    "cm ahead of the fore-leg tops (v4's default: 26.1 +- 10.3 cm, the sd from the head's",
    'pitch; the real scan, head raised: 24 cm) and hip to neck is 1.295 +- 0.072 m (v4 1.312',
    '+- 0.101; real 1.29). Coverage barely moves (32 test scans, `python -m semkp.realism',
    'input=V5/test reference=V4/test limit=32`, v5 against the v4 default): own side 99.17',
    'against 99.15 %, points more than 10 cm below the leg tops 1.18 against 1.18 %, more than',
    '20 cm ahead of the neck 0.33 against 0.27 % (the keypoint is now nearer the fore legs',
    'when the head is lowered), behind the hip 0.46 against 0.51 %, points below z -0.9 m 1',
    "against 1 a scan (15 of the 32 v5 scans have some, all 37 of them lower-row points past the animal's midline: far-side glimpses; own side over 60 scans 99.20 %), bounding box z 1.14 against 1.18 m, leg tops below hip/neck 0.69",
    '(0.64..0.76) against 0.71 (0.62..0.81) m. The animals themselves differ a little (leg',
    "tops fore-hind 0.90 against 0.88 m): a scan's draws follow from its redraws, and the new",
    "neck changes which draws the cameras see. The table at the top is v5's (32 test scans, measured by this script on the quiet machine, 2026-12-22, where the whole default data set generated in 10.4 min with 2 jobs: nothing else ran); both v5 collections, every scan: `collections/`. The per-collection table does not depend on the generator's version (a collection's draws are seeded by its name).",
    '',
    '## How it got here: generator v4 (the default before v5, with the neck -40..+40; measured 2026-12-21/22)',
    '',
    "- Generator v4 draws the herd wider (spread 0.35 of each range, 10 % past its ends; v3: 0.25 and none), the hip keypoint further behind the hind-leg tops (animal.hip_keypoint_behind 0.15; about 12 cm, the real annotation 16 cm), raised and lowered heads (neck pitch -40..+40 degrees since 2026-12-21; -30..+40 before), the crop's ends per scan, the lower rows' threshold 15 cm past the centre and the camera rows of the real scan (conf/cameras/rig17.yaml).",
    "- Some scans now have strays below z -0.9 m (12 of the 32 here; 17 with v4's first default), from the lower rows' far-side glimpses; but the own-side share (98.5 %) is below the >= 99 % bound, and the cloud now reaches further below the leg tops than the real one (1.2 % of points more than 10 cm below them, against 0.4 % and the bound 0.2..1 %; 10.0 cm from the leg tops to the 1st percentile of z against 5.4 cm and 3..9 cm). v3 met those two bounds and had no point below -0.85 m. Where the points past the midline come from (40 scans of v4's test collection): the lower rows' about 146 a scan, of which 34 lie within 10 cm of the front legs along the race (the real scan: all of its 28), 31 within 10 cm of the hind legs and 81 elsewhere along the belly; the upper rows' about 141, nearly all within 15 cm below the hip and neck height or above it (the back's far side past the spine). So the body lets the lower rows see the far side along the whole belly, where the real one hides it but under the brisket, and the upper rows see more of the back's far side than the real rig. The upper rows' threshold 4 cm nearer (rig.depth_clamp_margin_upper -0.04) gave 98.75 % over 32 scans, with more redraws: not a fix on its own.",
    "- Bounding box y 1.67 m (1.46..1.88) against the real 1.68 m (v3: 1.53 in every scan); z 1.18 against 1.35 m (the real scan's head is raised more than most).",
    '- Registration error p95 9.5 mm against the real ~7 mm.',
    "- Speed: the whole default data set generates in 10.4 min with 2 jobs on the quiet machine (v5, 2026-12-22, the Speed section above; target <= 15 min); v4 with the neck -40..+40 took 13.5 min (2026-12-21), v4's first default 15.0 min (2026-12-19), v3 10.9 min. One draw of an animal takes about 0.8 s of one core, but an animal whose keypoints the cameras do not see is redrawn (up to 6 draws): the scans timed above, of the `bench` collection, took 2-6 draws each, hence 3-6 s. Over the default data set it comes to 4.4 s of core time a scan, geodesics included (v4's wider herd and the hip keypoint further back redraw more often than v3's).",
    "- How far past the midline (2026-12-22, the first 30 scans of today's test collection, the midline as the own-side share defines it: mid-way between the left and right leg tops, one x per scan): the lower rows put 1.20 % of their points past it (the real lower-row cameras 0..0.7 %), a median 5.7 cm past (quartiles 2.4 / 9.2 cm), at a median z of -0.62 m (the belly's underside; a tenth above z 0.16 m, on the head); the upper rows put 2.10 % past it, a median 2.6 cm (56 % within 3 cm), at z 0.04..0.30 m (the top of the back and the raised head). So the upper rows, not the lower, are the larger share of what keeps the own-side share below 99 %, and most of it lies within a few centimetres of the spine: a side camera tilted 25 degrees down keeps what lies before its threshold plane, which is normal to its optical axis, and above the axis that plane lies past the race's centre (a real camera's depth threshold does the same), so the top of the back past the spine comes through. Reproduce: `python experiments/synthetic/past_midline.py`.",
    "- The own-side share against the animal's own midline (2026-12-22; `semkp.scan_stats.midline_x` is now the line through the mid-points of the fore and of the hind leg-top pairs, so it turns with a yawed animal). Measured against one x per scan, as above, the share fell with the animal's yaw: over 60 scans of today's test collection 99.08 % at |yaw| below 2 degrees, 99.05 % at 2-4, 98.45 % at 4-6, 98.36 % at 6-9 and 97.75 % past 9 (correlation with |yaw| -0.56): a yawed animal's back, near the spine at the head and rump ends, lies across a line parallel to the race (at 7 degrees, up to 10 cm across it 0.8 m from the middle). Against its own midline the share is 99.06-99.29 % in every yaw band (mean 99.17 %; 99.15 % on the 32 scans of the table), so today's default meets the >= 99 % bound while 12 of the 32 scans have points below z -0.9 m, all 38 of them lower-row points past the midline (far-side glimpses). Past the animal's midline (`python experiments/synthetic/past_midline.py`, 30 scans): the lower rows 0.71 % of their points (quartiles 9.0 / 11.0 / 12.7 cm past it, median z -0.76 m: the far legs seen under the body), the upper rows 1.03 % (median 1.7 cm past, 74 % within 3 cm, median z 0.11 m: the top of the back at the spine). The real scan's 99.5 % is the figure given with the rig's data (its animal yawed 6.5 degrees); how its midline was drawn is not recorded. The walk preset: 98.92 % against its own midline (60 scans; 98.57 % by one x), its lower rows 1.12 % past it (the swung legs open the view under the belly to the far legs; median z -0.75 m).",
    "- The `walk` preset (today's default with `posture.gait_coupling: 1`, a candidate; 2026-12-22, `python -m semkp.realism input=WALK/test reference=DEFAULT/test limit=32`), walk against today's default, the real scan in brackets: own-side 98.48 against 98.46 % (99.5), points more than 10 cm below the leg tops 1.40 against 1.18 % (0.4), leg tops to the 1st percentile of z 11.0 against 10.0 cm (5.4), below z -0.75 m 0.43 against 0.36 % (0.1), more than 20 cm ahead of the neck 0.16 against 0.27 % (0.0), behind the hip 0.49 against 0.51 % (0.1), points below -0.9 m 3 against 1 a scan. The walk moves no coverage number towards the real scan and the below-the-leg-tops ones slightly away (a walk always has a leg swung out); the default data set is unchanged by the option.",
]


def collections_markdown(g) -> list[str]:
    """How the default's training and test collections differ: what was drawn for each
    (semkp.synthetic.collection), as a table."""
    a, b = draw_collection(g, "train"), draw_collection(g, "test")
    build = lambda c: 1000 * np.linalg.norm(c.calib.true.t - c.calib.nominal.t, axis=1).mean()
    resid = lambda c: 1000 * np.linalg.norm(c.calib.merged.t - c.calib.true.t, axis=1).mean()
    rows = [("camera moved by the rebuild (mean)", f"{build(a):.1f} mm", f"{build(b):.1f} mm"),
            ("calibration residual (mean translation)", f"{resid(a):.2f} mm", f"{resid(b):.2f} mm"),
            ("kicked cameras (from scan)", str(a.drawn["kicked_cameras"] or "none"),
             str(b.drawn["kicked_cameras"] or "none")),
            ("lower rows raised for the herd's leg tops", f"{100 * a.drawn['lower_z_follow']:+.1f} cm",
             f"{100 * b.drawn['lower_z_follow']:+.1f} cm"),
            ("lower rows' height z", f"{a.drawn['lower_z']:.3f} m", f"{b.drawn['lower_z']:.3f} m"),
            ("background crop along y", "%.3f .. %.3f m" % tuple(a.drawn["box_y"]),
             "%.3f .. %.3f m" % tuple(b.drawn["box_y"]))]
    for key in ("noise_scale", "hole_scale", "flying_scale"):
        rows.append((f"{key.replace('_', ' ')} (multiplier)", f"{a.drawn[key]:.2f}", f"{b.drawn[key]:.2f}"))
    rows.append(("missing-frame probability", f"{a.drawn['missing_frame_probability']:.4f}",
                 f"{b.drawn['missing_frame_probability']:.4f}"))
    for key in ("hip_height", "body_length", "chest_depth", "rib_width", "hip_width",
                "neck_diameter"):
        rows.append((f"{key.replace('_', ' ')} mean shift", f"{100 * a.drawn['size_shift'][key]:+.1f} %",
                     f"{100 * b.drawn['size_shift'][key]:+.1f} %"))
    rows += [("hump / tail rate", f"{a.drawn['hump_probability']:.2f} / {a.drawn['tail_probability']:.2f}",
              f"{b.drawn['hump_probability']:.2f} / {b.drawn['tail_probability']:.2f}")]
    for key in ("leg_swing", "neck_pitch", "yaw"):
        rows.append((f"posture range: {key.replace('_', ' ')}", f"+-{a.drawn['posture'][key]:.1f} deg",
                     f"+-{b.drawn['posture'][key]:.1f} deg"))
    return ["", "## The default's two data collections", "",
            "Drawn by `semkp.synthetic.collection.draw_collection` (seeded by the cohort name; "
            "spreads in the `collection:` section of conf/synthetic/default.yaml):", "",
            "| per-collection parameter | train collection | test collection |", "|---|---|---|"
            ] + [f"| {x} | {y} | {z} |" for x, y, z in rows]


def realism_markdown(s: dict, g, one_scan: list[float], ds: tuple | None) -> str:
    from semkp.realism import _cell
    for i, axis in enumerate("xyz"):
        s[f"extent_{axis}"] = {k: s["extent"][k][i] for k in ("mean", "min", "max")}
    mm = lambda v: f"{1000 * v:.1f} mm"
    rows = [(label, _cell(s, key, unit), real, bound) for key, label, unit, real, bound in TABLE]
    rows += [
        ("keypoint snap, true keypoint to the scan (median / max)",
         f"{mm(s['snap_median'])} / {mm(s['snap_max'])}", "0 (annotated on points)", ""),
        ("registration error between cameras (p50 / p95)",
         f"{mm(s['registration_p50'])} / {mm(s['registration_p95'])}", "p95 ~ 7 mm", "few mm"),
        ("frame (head -y, right -x, z up) in every scan", str(s["frame_ok_all"]), "", "yes"),
        ("scans with points below z -0.9 m", f"{s['scans_with_deep']} of {s['n_scans']}",
         "1 of 1", "some"),
    ]
    lines = [
        "# Realism of the synthetic scans",
        "",
        f"Measured by `benchmarks/bench_synthetic.py` on {s['n_scans']} scans of the test "
        "collection of the default generator config (`conf/synthetic/default.yaml`, "
        f"version {g.version}, 20000 points, 424 x 240 depth images), against the real "
        "annotated scan of the rig (docs/RIG.md). Synthetic values: cohort mean (per-scan "
        "min..max). The same table for any folder: `python -m semkp.realism input=DIR "
        "reference=DIR`.",
        "",
        "| quantity | synthetic | real scan | bound on the mean |",
        "|---|---|---|---|",
    ] + [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows] + [
        "",
        "## Speed (this machine)",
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
    lines += collections_markdown(g)
    lines += NOTES
    lines += EXTRA_NOTES
    lines += ["", "![a synthetic scan](realism_0000.png)", "",
              "Views: side (from -x, the animal's right), top, front (from -y); colours are "
              "camera ids (the real rig's: right side 0-4 and 10-12, left side 5-8 and "
              "13-16, top 9); crosses are the keypoints.", ""]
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
            print(f"| realism: {k} | {v} | |")
        if out_dir is not None:
            (out_dir / "REALISM.md").write_text(realism_markdown(s, g, one, ds))
            print(f"wrote {out_dir / 'REALISM.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
