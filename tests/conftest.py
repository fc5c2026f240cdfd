"""Shared fixtures: small analytic clouds written in the original file layout."""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import pytest

from semkp import io


#: Overrides that shrink the real train config to the tiny synthetic preset (8 + 4 scans
#: of 2048 points) and a narrow PointNet++; each test file adds what it needs.
TINY_DATA = ["synthetic@data.source.generator=tiny", "data.num_workers=0",
             "data.batch_size=2", "data.train_points=1024"]
TINY_PN2 = ["backbone.npoint=[256,64,16,8]", "backbone.width=0.25"]


def sphere_points(n: int, seed: int = 0, radius: float = 1.0) -> np.ndarray:
    """n points uniformly on a sphere of the given radius, (n, 3) float64."""
    p = np.random.default_rng(seed).normal(size=(n, 3))
    return radius * p / np.linalg.norm(p, axis=1, keepdims=True)


def write_raw_scan(root, name: str, points: np.ndarray, keypoints: np.ndarray,
                   camera: np.ndarray | None = None) -> None:
    io.write_ply(root / io.CLOUDS / f"{name}.ply", points, camera=camera)
    io.write_annotations(root / io.ANNOTATIONS / f"{name}.csv", keypoints)


@pytest.fixture
def raw_root(tmp_path):
    """A ROOT with two good 1500-point ellipsoid scans (6 keypoints each)."""
    rng = np.random.default_rng(1)
    for i in range(2):
        p = sphere_points(1500, seed=i) * [0.4, 0.9, 0.6]
        write_raw_scan(tmp_path, f"cow{i}", p, p[[0, 10, 20, 30, 40, 50]] + 0.002,
                       camera=rng.integers(0, 17, len(p)))
    return tmp_path
