"""Time `semkp.augment.apply` with every augmentation on (issue 4: <= 5 ms on one core).

A 20000-point, 17-camera, 6-keypoint scan with random geodesics (apply's cost does not
depend on the values). Single thread; the median of many runs, parameters drawn afresh
for each run (drawing is timed separately).

    OMP_NUM_THREADS=1 python benchmarks/bench_augment.py [--runs 300] [--points 20000]
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # before numpy loads its BLAS

import argparse
import time

import numpy as np

from semkp.augment import apply, compute_targets, sample_params
from semkp.scan import CATTLE, Scan

ALL = {"calibration": {"enabled": True}, "dropout": {"enabled": True}, "scale": {"enabled": True},
       "flip": {"enabled": True, "prob": 1.0}, "shear_sideway": {"enabled": True},
       "shear_forward": {"enabled": True}}


def make_scan(n: int = 20000, cameras: int = 17, m: int = 6, seed: int = 0) -> Scan:
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 3)).astype(np.float32) * [0.4, 0.8, 0.6]
    normals = rng.normal(size=(n, 3)).astype(np.float32)
    return Scan(points=pts, camera=rng.integers(0, cameras, n), keypoint_index=rng.choice(n, m, False),
                keypoints=pts[:m], geodesic=rng.random((n, m)) * 2.0, normals=normals,
                curvature=rng.random(n).astype(np.float32), name="bench")


def median_ms(fn, runs: int) -> tuple[float, float, float]:
    """(median wall ms, 90th percentile wall ms, median CPU ms of this process). The CPU
    time leaves out time the scheduler gave to other processes on a shared machine."""
    ts, cs = [], []
    for _ in range(runs):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
    ts = np.array(ts) * 1e3
    return float(np.median(ts)), float(np.percentile(ts, 90)), float(np.median(cs) * 1e3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=300)
    ap.add_argument("--points", type=int, default=20000)
    args = ap.parse_args()
    scan = make_scan(args.points)
    cams = np.unique(scan.camera)
    rng = np.random.default_rng(1)
    params = [sample_params(rng, ALL, cams, CATTLE) for _ in range(args.runs)]
    ref = {"form": "reference", "eps": 10}

    def rows():
        it = iter(params)
        it2 = iter(params)
        return [
            ("sample_params", median_ms(lambda: sample_params(rng, ALL, cams, CATTLE), args.runs)),
            ("apply, loader path", median_ms(lambda: apply(scan, next(it), ref, extras=False), args.runs)),
            ("apply, with extras", median_ms(lambda: apply(scan, next(it2), ref), args.runs)),
            ("no-aug targets", median_ms(lambda: compute_targets(scan, ref), args.runs)),
        ]

    print(f"{args.points} points, 17 cameras, 6 keypoints, every augmentation on (flip p=1), "
          f"single thread, median of {args.runs} runs")
    print("loader path: extras=False, what the training loader calls (no normals/curvature/Dg* out)")
    for title, tune in (("glibc malloc defaults", False),
                        ("malloc keeps freed memory (semkp.memory.keep_freed_memory, as in loader workers)", True)):
        if tune:
            from semkp.memory import keep_freed_memory
            keep_freed_memory()
        for _ in range(10):  # warm-up: imports, allocator
            apply(scan, params[0], ref)
        print(f"-- {title}")
        for name, (med, p90, cpu) in rows():
            print(f"  {name:20s} median {med:6.2f} ms  p90 {p90:6.2f} ms  (CPU median {cpu:5.2f} ms)")


if __name__ == "__main__":
    main()
