"""One synthetic scan, one cohort, one data set.

A scan: draw an animal (seeded by (seed, cohort, index), so results do not depend on
order or n_jobs), build its body, place it in the race, render the 17 depth frames from
the cohort's true camera poses, merge with the nominal poses, remove the race by the
race box, filter (ROR, SOR) and downsample to n_points. The annotation is, for each
true (surface) keypoint, the nearest point of the filtered cloud -- a point of the
scan, as in the real data where annotators click cloud points; an animal whose
keypoints the cameras do not see is redrawn.

A cohort on disk is the original layout: ROOT/<cohort>/clouds/NAME.ply (camera id as
`label`), ROOT/<cohort>/annotations/NAME.csv, then semkp.preprocess fills
ROOT/<cohort>/preprocessed_data/. ROOT/<cohort>/calibration.json records the cohort's
nominal and true camera poses.
"""
from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from semkp import io
from semkp.synthetic.body import KEYPOINT_MIRROR, build_body, fit_in_race, place_in_rig, rig_transform
from semkp.synthetic.config import GeneratorConfig, parse_config
from semkp.synthetic.filters import downsample_keeping, filter_cloud, random_subset
from semkp.synthetic.params import AnimalParams, sample_animal
from semkp.synthetic.collection import Collection, collection_of, draw_collection, scan_rig
from semkp.synthetic.rig import Intrinsics, cohort_seed
from semkp.synthetic.scene import race_box_mask, race_mesh
from semkp.synthetic.sensor import RayScene, capture


@dataclass
class SyntheticScan:
    """points (n,3) float32 and camera (n,) int64 in the rig frame; keypoints (6,3)
    the annotation: for each keypoint the cloud point nearest to it, as an annotator
    clicks a point of the cloud (CATTLE order); true_keypoints (6,3) float64 on the body
    surface; dense_snap (6,) m, true keypoint to the filtered cloud before
    downsampling (is it on the seen surface?); the animal that was drawn."""
    name: str
    points: np.ndarray
    camera: np.ndarray
    keypoints: np.ndarray
    true_keypoints: np.ndarray
    dense_snap: np.ndarray
    params: AnimalParams
    attempt: int = 0        # which draw of the animal (see synthesize_scan) this is


def scan_name(cohort: str, index: int) -> str:
    return f"{cohort}_{index:04d}"


MAX_ATTEMPTS = 6  # draws per scan before settling for the best one (see synthesize_scan)


def draw_animal(g: GeneratorConfig, coll: Collection, index: int, attempt: int = 0
                ) -> tuple[AnimalParams, np.random.Generator]:
    """The animal (fitted into the race) and the generator that then drives its sensor
    noise; both from the seed words (seed, cohort, index[, attempt]), drawn from the
    collection's population."""
    words = cohort_seed(g.seed, coll.cohort) + [int(index)] + ([int(attempt)] if attempt else [])
    rng = np.random.default_rng(words)
    p = sample_animal(rng, coll.animal, coll.posture)
    # 1 cm clear of the race box, so the box never cuts the trunk
    p = fit_in_race(p, coll.rig.race_width / 2 - coll.rig.box_margin - 0.01)
    return p, rng


def render_animal(g: GeneratorConfig, coll: Collection, p: AnimalParams,
                  rng: np.random.Generator, name: str = "scan", index: int = 0
                  ) -> SyntheticScan:
    """The filtered, downsampled merged scan of animal p, scan `index` of its cohort
    (see the module docstring)."""
    r, s = scan_rig(g, coll, index), coll.sensor   # the collection's rig, this scan's crop
    body = place_in_rig(build_body(p), rig_transform(p, r.race_center_x, r.floor_z,
                                                     r.animal_y))
    scene = RayScene([body.mesh, race_mesh(r)])  # geometry 0 = the animal
    intr = Intrinsics.d435(s)
    cal, depth = coll.calib, coll.max_depth()
    local = index % g.collection.scans_per_collection if g.collection.scans_per_collection else index
    clouds, ids = [], []
    for c in range(len(cal.nominal.t)):                  # camera ids 0..k-1 (the layout)
        drop = s.pixel_dropout_top if cal.nominal.row[c] == 2 else s.pixel_dropout_side
        R, t = cal.render_pose(c, local)
        pts = capture(scene, intr, R, t, cal.merged.R[c], cal.merged.t[c], s, drop, rng,
                      max_depth=float(depth[c]))
        clouds.append(pts)
        ids.append(np.full(len(pts), c, np.int64))
    pts, cam = np.concatenate(clouds), np.concatenate(ids)
    inside = race_box_mask(pts, r)
    pts, cam = pts[inside], cam[inside]
    sub = random_subset(len(pts), g.filter.max_points, rng)
    pts, cam = pts[sub], cam[sub]
    f = g.filter
    keep = filter_cloud(pts, f.ror_radius, f.ror_min_neighbors, f.sor_k, f.sor_std_ratio)
    pts, cam = pts[keep], cam[keep]
    # The annotation: the point of the filtered cloud nearest to each true keypoint;
    # it stays in the downsampled cloud, so every keypoint is a vertex of the scan.
    d2 = ((pts[None, :, :] - body.keypoints[:, None, :]) ** 2).sum(-1)   # (6, n)
    clicked = d2.argmin(axis=1)
    final = downsample_keeping(len(pts), g.n_points, clicked, rng, name)
    points = pts[final].astype(np.float32)
    return SyntheticScan(name=name, points=points, camera=cam[final],
                         keypoints=pts[clicked].astype(np.float32).astype(np.float64),
                         true_keypoints=body.keypoints,
                         dense_snap=np.sqrt(d2[np.arange(len(clicked)), clicked]), params=p)


def synthesize_scan(g: GeneratorConfig, coll: Collection, index: int) -> SyntheticScan:
    """Scan `index` of the collection's cohort (deterministic for g.seed).

    An animal whose keypoints the cameras do not see (a keypoint farther than
    filter.max_keypoint_gap from the filtered cloud: e.g. the leg tops of a short, yawed
    animal below the lower cameras' view) is redrawn, as an annotator would skip that
    scan; after MAX_ATTEMPTS draws the best one is kept."""
    best = None
    for attempt in range(MAX_ATTEMPTS):
        p, rng = draw_animal(g, coll, index, attempt)
        scan = render_animal(g, coll, p, rng, scan_name(coll.cohort, index), index)
        scan.attempt = attempt
        if best is None or scan.dense_snap.max() < best.dense_snap.max():
            best = scan
        if scan.dense_snap.max() <= g.filter.max_keypoint_gap:
            break
    return best


def write_scan(root: Path, scan: SyntheticScan, render: bool = False) -> None:
    """clouds/NAME.ply and annotations/NAME.csv (atomic), plus renders/NAME.png."""
    io.write_ply(root / io.CLOUDS / f"{scan.name}.ply", scan.points, camera=scan.camera)
    io.write_annotations(root / io.ANNOTATIONS / f"{scan.name}.csv", scan.keypoints)
    if render:
        from semkp.viz import render_scan
        render_scan(root / "renders" / f"{scan.name}.png", scan.points, scan.camera,
                    scan.keypoints, title=scan.name)


def _scan_job(g: GeneratorConfig, root: Path, cohort: str, index: int, render: bool) -> str:
    scan = synthesize_scan(g, draw_collection(g, cohort, collection_of(g, index)), index)
    write_scan(root, scan, render)
    return scan.name


def _pose(R: np.ndarray, t: np.ndarray) -> dict:
    return {"R": R.tolist(), "t": t.tolist()}


def _write_calibration(path: Path, collections: list[Collection]) -> None:
    """ROOT/<cohort>/calibration.json: per collection, what was drawn for it and every
    camera's designed, true (as built), calibrated and kicked poses."""
    data = {"cohort": collections[0].cohort if collections else None, "collections": [
        {"index": co.index, "drawn": co.drawn, "cameras": [
            {"id": c, "side": int(co.calib.nominal.side[c]), "row": int(co.calib.nominal.row[c]),
             "nominal": _pose(co.calib.nominal.R[c], co.calib.nominal.t[c]),
             "true": _pose(co.calib.true.R[c], co.calib.true.t[c]),
             "calibrated": _pose(co.calib.merged.R[c], co.calib.merged.t[c]),
             "kicked_from_scan": int(co.calib.kick_from[c]),
             "kicked": _pose(co.calib.kicked_R[c], co.calib.kicked_t[c])}
            for c in range(len(co.calib.nominal.t))]}
        for co in collections]}
    with io.atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1))


def generate_cohort(g: GeneratorConfig, root: str | Path, cohort: str, count: int,
                    n_jobs: int = 1, render: bool = False, progress: bool = True,
                    preprocess: bool = True, overwrite: bool = False, log=None) -> Path:
    """Write cohort `cohort` (count animals) under ROOT/<cohort>/ and preprocess it.
    Scans whose PLY and CSV both exist are kept unless overwrite. Returns the folder."""
    from tqdm import tqdm

    g = parse_config(g)
    log = log or (lambda s: print(s, file=sys.stderr))
    folder = Path(root) / cohort
    ks = sorted({collection_of(g, i) for i in range(count)})
    _write_calibration(folder / "calibration.json", [draw_collection(g, cohort, k) for k in ks])
    todo = [i for i in range(count) if overwrite or not (
        (folder / io.CLOUDS / f"{scan_name(cohort, i)}.ply").is_file()
        and (folder / io.ANNOTATIONS / f"{scan_name(cohort, i)}.csv").is_file())]
    bar = dict(total=len(todo), desc=f"synthesize {cohort}", unit="scan",
               disable=not progress, file=sys.stderr)
    if n_jobs == 1 or len(todo) <= 1:
        for i in tqdm(todo, **bar):
            _scan_job(g, folder, cohort, i, render)
    elif todo:
        from joblib import Parallel, delayed
        gen = Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
            delayed(_scan_job)(g, folder, cohort, i, render) for i in todo)
        for _ in tqdm(gen, **bar):
            pass
    if preprocess and count:
        from semkp.preprocess import preprocess_folder
        pp = g.preprocess
        summary = preprocess_folder(folder, m=len(KEYPOINT_MIRROR),  # the schema's m (body.SCHEMA)
                                    n_points=g.n_points, seed=g.seed,
                                    max_snap_distance=pp.max_snap_distance, n_jobs=n_jobs,
                                    overwrite=overwrite, progress=progress,
                                    target_form=pp.target_form, eps=pp.eps, t_coef=pp.t_coef,
                                    log=log)
        if summary.failed:
            from semkp.errors import SemkpError
            raise SemkpError(f"preprocess failed on {len(summary.failed)} scan(s): "
                             f"{summary.failed[0][1]}", folder)
    return folder


def generate_dataset(g, root: str | Path, n_jobs: int = 1, render: bool = False,
                     progress: bool = True, preprocess: bool = True,
                     overwrite: bool = False, log=None) -> Path:
    """Every cohort of the config under ROOT (ROOT/<cohort>/...). Returns ROOT."""
    g = parse_config(g)
    root = Path(root)
    for cohort, count in g.cohorts:
        generate_cohort(g, root, cohort, count, n_jobs=n_jobs, render=render,
                        progress=progress, preprocess=preprocess, overwrite=overwrite, log=log)
    # Written last: its presence marks the data set complete (no timings: same bytes).
    with io.atomic_path(root / "synthetic.json") as tmp:
        tmp.write_text(json.dumps({"digest": g.digest(), "config": g.to_dict()},
                                  indent=1, sort_keys=True))
    return root
