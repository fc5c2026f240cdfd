"""Preprocess cost against the bare potpourri3d solver, and the n_jobs=2 speed-up.

Targets (issue 2): one 20000-point scan <= 1.2x the bare solver (factorisation +
6 solves); a folder of 8 scans with n_jobs=2 <= 0.65x the time of n_jobs=1.
Usage: python benchmarks/bench_preprocess.py [--scans 8] [--points 20000]
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from benchmarks.common import machine, table, timeit  # noqa: E402
from semkp import io  # noqa: E402
from semkp.preprocess import preprocess_folder, preprocess_scan  # noqa: E402


def cattle_like_cloud(n: int, seed: int) -> np.ndarray:
    """A closed ellipsoid 0.7 x 1.6 x 0.6 m (normalised Gaussian directions, so denser at
    the ends): a stand-in of about the spacing of a real 20000-point scan."""
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    return (p * [0.35, 0.8, 0.3]).astype(np.float32)


def write_folder(root: Path, k: int, n: int) -> None:
    for i in range(k):
        p = cattle_like_cloud(n, i)
        io.write_ply(root / "clouds" / f"s{i}.ply", p, camera=np.arange(n) % 17)
        io.write_annotations(root / "annotations" / f"s{i}.csv", p[[0, 1, 2, 3, 4, 5]])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scans", type=int, default=8)
    ap.add_argument("--points", type=int, default=20000)
    args = ap.parse_args()
    import potpourri3d as pp3d

    tmp = Path(tempfile.mkdtemp())
    try:
        write_folder(tmp, args.scans, args.points)
        ply, csv = tmp / "clouds" / "s0.ply", tmp / "annotations" / "s0.csv"
        pts = io.read_ply(ply)["points"].astype(np.float64)

        def bare():
            solver = pp3d.PointCloudHeatSolver(pts)
            for i in range(6):
                solver.compute_distance(i)

        t_bare = timeit(bare, repeat=3)
        t_ours = timeit(lambda: preprocess_scan(ply, csv, tmp / "out.npz", m=6,
                                                n_points=args.points), repeat=3)
        folder = {}
        for jobs in (1, 2):
            t = time.perf_counter()
            s = preprocess_folder(tmp, n_points=args.points, n_jobs=jobs, overwrite=True,
                                  progress=False)
            folder[jobs] = time.perf_counter() - t
            assert s.done == args.scans and not s.failed
        print(f"machine: {machine()}")
        print(table(["measure", "seconds", "ratio", "target"], [
            [f"bare potpourri3d, {args.points} pts, factorise + 6 solves", t_bare, 1.0, ""],
            ["semkp preprocess_scan, same scan", t_ours, t_ours / t_bare, "<= 1.2"],
            [f"folder of {args.scans}, n_jobs=1", folder[1], 1.0, ""],
            [f"folder of {args.scans}, n_jobs=2", folder[2], folder[2] / folder[1], "<= 0.65"],
        ]))
    finally:
        shutil.rmtree(tmp)


if __name__ == "__main__":
    main()
