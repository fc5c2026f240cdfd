"""Analytic point clouds with known geometry, shared by the tests and the benchmarks."""
from __future__ import annotations

import numpy as np


def ellipsoid_cloud(n: int, axes=(1.0, 0.35, 0.65), seed: int = 0) -> np.ndarray:
    """(n, 3) float32 points uniform by area on an ellipsoid with these semi-axes (m).
    The default is about the size of a cow's body: 2.0 x 0.7 x 1.3 m."""
    rng = np.random.default_rng(seed)
    a, b, c = axes
    gmax = max(b * c, a * c, a * b)
    out, got = [], 0
    while got < n:  # area-uniform by rejection on the sphere's area-scaling factor
        u = rng.standard_normal((2 * n, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        g = np.sqrt((b * c * u[:, 0]) ** 2 + (a * c * u[:, 1]) ** 2 + (a * b * u[:, 2]) ** 2)
        keep = rng.uniform(0, gmax, len(u)) < g
        out.append(u[keep] * np.asarray(axes))
        got += int(keep.sum())
    return np.concatenate(out)[:n].astype(np.float32)
