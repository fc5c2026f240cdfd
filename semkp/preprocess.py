"""`python -m semkp.preprocess root=DIR`: raw scans -> training files.

For each ROOT/clouds/NAME.ply with ROOT/annotations/NAME.csv: keep `n_points` by a
seeded random subset (padding by repeated points when the scan is smaller, as the
original implementation did), snap each annotated keypoint to its nearest point,
compute heat-method geodesics and the RBF target, and write
ROOT/preprocessed_data/NAME.npz atomically. Scans whose npz is newer than both
inputs are skipped unless overwrite=true. A bad scan is reported on one line and
skipped; the exit status is 1 if any failed.
"""
from __future__ import annotations

import sys
import time
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from semkp import io
from semkp.errors import SemkpError
from semkp.geodesic import LAPLACIAN_K, geodesic_distances, knn, normals_and_curvature, rbf
from semkp.scan import Scan


#: Neighbours for PCA normals and curvature (a common choice; 30 costs 2.5x more).
NORMAL_K = 12


@dataclass
class PreprocessSummary:
    done: int = 0
    skipped: int = 0
    failed: list[tuple[str, str]] = field(default_factory=list)  # (file, one-line problem)
    seconds: float = 0.0

    def line(self) -> str:
        return (f"preprocess: {self.done} done, {self.skipped} skipped, {len(self.failed)} failed, "
                f"{self.seconds:.1f} s")


def subset_indices(n: int, n_points: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (n_points,) of a random subset in file order, or, when n < n_points, all
    points followed by random repeats (the original implementation's padding)."""
    if n >= n_points:
        return np.sort(rng.choice(n, n_points, replace=False))
    return np.concatenate([np.arange(n), rng.choice(n, n_points - n, replace=True)])


def scan_seed(seed: int, name: str) -> list[int]:
    """Per-scan seed from (seed, name): results do not depend on order or n_jobs."""
    return [int(seed), zlib.crc32(name.encode())]


def preprocess_scan(ply: Path, csv: Path, out: Path, m: int, n_points: int = 20000,
                    seed: int = 0, max_snap_distance: float = 0.05, target_form: str = "reference",
                    eps: float = 10.0, t_coef: float = 1.0) -> Scan:
    """Preprocess one scan and write `out` atomically; returns the Scan written.
    Raises SemkpError (naming the file) on bad input; nothing is written then."""
    raw = io.read_ply(ply)
    pts = raw["points"]
    if pts.shape[0] < 2:
        raise SemkpError(f"cloud has {pts.shape[0]} point(s); at least 2 needed", ply)
    if not np.isfinite(pts).all():
        bad = int((~np.isfinite(pts)).any(axis=1).sum())
        raise SemkpError(f"{bad} point(s) with NaN or inf coordinates", ply)
    annotated = io.read_annotations(csv, m)
    rows = subset_indices(pts.shape[0], n_points, np.random.default_rng(scan_seed(seed, ply.stem)))
    pts = pts[rows]
    dist, kp_index = cKDTree(pts).query(annotated)
    far = np.flatnonzero(dist > max_snap_distance)
    if far.size:
        j = int(far[0])
        raise SemkpError(f"keypoint {j} is {dist[j] * 100:.1f} cm from every point "
                         f"(max_snap_distance {max_snap_distance * 100:.1f} cm)", csv)
    nn_idx = knn(pts.astype(np.float64), LAPLACIAN_K)[1]
    if raw["normals"] is not None and raw["curvature"] is not None:
        normals, curvature = raw["normals"][rows], raw["curvature"][rows]
    else:  # PCA on the nearest NORMAL_K of the neighbourhoods the geodesic step needs anyway
        normals, curvature = normals_and_curvature(pts, nn_idx[:, :NORMAL_K])
    try:
        geo = geodesic_distances(pts, kp_index, t_coef=t_coef, knn_idx=nn_idx, name=str(ply))
    except SemkpError as e:
        raise SemkpError(e.problem.split(": ", 1)[-1], ply) from None
    camera = raw["camera"][rows] if raw["camera"] is not None else None
    scan = Scan(points=pts, camera=camera, keypoint_index=kp_index, keypoints=pts[kp_index],
                geodesic=geo, normals=normals, curvature=curvature, name=ply.stem)
    io.write_npz(out, scan, rbf(geo, target_form, eps))
    return scan


def _job(ply: Path, csv: Path, out: Path, kwargs: dict) -> tuple[str, str, str]:
    """One scan in a worker: ('done'|'failed', file, message). Warnings become messages."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            preprocess_scan(ply, csv, out, **kwargs)
        except SemkpError as e:
            return "failed", str(e.path or ply), str(e)
    note = "; ".join(str(w.message) for w in caught)
    return "done", str(ply), note


#: preprocess_folder's options and the config file each default is written in.
OPTIONS = {"n_points": "preprocess", "seed": "preprocess", "max_snap_distance": "preprocess",
           "t_coef": "preprocess", "n_jobs": "preprocess", "overwrite": "preprocess",
           "progress": "preprocess", "m": "keypoints/cattle", "target_form": "target/reference",
           "eps": "target/reference"}


def preprocess_options(**given) -> dict:
    """preprocess_folder's options: conf/preprocess.yaml's values (m: the cattle schema's
    keypoint count, target_form / eps: conf/target/reference.yaml), `given` over them."""
    from semkp.cli import conf_values
    unknown = sorted(set(given) - set(OPTIONS))
    if unknown:
        raise SemkpError(f"preprocess: unknown option {unknown[0]}; expected one of {', '.join(OPTIONS)}")
    pre, tgt = conf_values("preprocess"), conf_values("target/reference")
    out = {k: pre[k] for k, src in OPTIONS.items() if src == "preprocess"}
    out.update(m=len(conf_values("keypoints/cattle")["names"]), target_form=tgt["form"], eps=tgt["eps"])
    return {**out, **given}


def preprocess_folder(root: str | Path, log=print, **options) -> PreprocessSummary:
    """Preprocess every ROOT/clouds/*.ply; see the module docstring. `options`: any of
    OPTIONS; the others take their config file's value (preprocess_options)."""
    o = preprocess_options(**options)
    m, n_points, seed, max_snap_distance = o["m"], o["n_points"], o["seed"], o["max_snap_distance"]
    n_jobs, overwrite, progress, t_coef = o["n_jobs"], o["overwrite"], o["progress"], o["t_coef"]
    target_form, eps = o["target_form"], o["eps"]
    t0 = time.perf_counter()
    root = Path(root)
    clouds = root / io.CLOUDS
    if not clouds.is_dir():
        raise SemkpError(f"no '{io.CLOUDS}' folder (expected ROOT/clouds/*.ply)", root)
    out_dir = root / io.PREPROCESSED
    summary, jobs = PreprocessSummary(), []
    kwargs = dict(m=m, n_points=n_points, seed=seed, max_snap_distance=max_snap_distance,
                  target_form=target_form, eps=eps, t_coef=t_coef)
    # A killed run leaves no file under a final name, only atomic_path temps: remove
    # those of dead writers (a live concurrent run's are kept) and never read them.
    io.remove_stale_temps(out_dir)
    for ply in sorted(p for p in clouds.glob("*.ply") if not io.is_temp_or_hidden(p)):
        csv, out = root / io.ANNOTATIONS / f"{ply.stem}.csv", out_dir / f"{ply.stem}.npz"
        if (not overwrite and out.is_file() and csv.is_file()
                and out.stat().st_mtime >= max(ply.stat().st_mtime, csv.stat().st_mtime)):
            summary.skipped += 1
            continue
        jobs.append((ply, csv, out))
    if jobs:
        results = _run_jobs(jobs, kwargs, n_jobs, progress)
        for status, file, message in results:
            if status == "done":
                summary.done += 1
                if message:
                    log(f"warning: {message}")
            else:
                summary.failed.append((file, message))
                log(f"FAILED {message}")
    summary.seconds = time.perf_counter() - t0
    return summary


def _run_jobs(jobs, kwargs, n_jobs, progress):
    from tqdm import tqdm
    bar = dict(total=len(jobs), desc="preprocess", unit="scan", disable=not progress,
               file=sys.stderr)
    if n_jobs == 1 or len(jobs) == 1:
        return [_job(*j, kwargs) for j in tqdm(jobs, **bar)]
    from joblib import Parallel, delayed
    gen = Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
        delayed(_job)(*j, kwargs) for j in jobs)
    return list(tqdm(gen, **bar))


def main(cfg) -> int:
    """Hydra entry point body; returns the exit status."""
    from semkp.scan import KeypointSchema
    try:
        if cfg.root is None or str(cfg.root) in ("", "???"):
            raise SemkpError("preprocess needs root=DIR (a folder with clouds/ and annotations/)")
        schema = KeypointSchema.from_config(cfg.keypoints)
        summary = preprocess_folder(
            cfg.root, m=schema.m, n_points=cfg.n_points, seed=cfg.seed,
            max_snap_distance=cfg.max_snap_distance, n_jobs=cfg.n_jobs, overwrite=cfg.overwrite,
            progress=cfg.progress, target_form=cfg.target.form, eps=cfg.target.eps,
            t_coef=cfg.t_coef, log=lambda s: print(s, file=sys.stderr))
    except SemkpError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(summary.line())
    return 1 if summary.failed else 0


if __name__ == "__main__":
    from semkp.cli import hydra_entry
    hydra_entry("preprocess", main)
