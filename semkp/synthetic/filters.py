"""Outlier filters of a merged cloud, as the real pipeline applies them (docs/RIG.md):
radius outlier removal (ROR), then statistical outlier removal (SOR), on a scipy
KD-tree; and the random subsets before and after."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from semkp.errors import SemkpError


def random_subset(n: int, k: int, rng: np.random.Generator) -> np.ndarray:
    """Sorted indices of k of n items without replacement (all of them if k >= n)."""
    if k >= n:
        return np.arange(n)
    return np.sort(rng.choice(n, k, replace=False))


def filter_cloud(points: np.ndarray, radius: float, min_neighbors: int, k: int,
                 std_ratio: float) -> np.ndarray:
    """Indices of the points kept by ROR then SOR. points (n,3) metres.

    One k-NN query serves both filters (the slow part at ~1e5 points): SOR's statistic
    is taken over the ROR survivors, from their neighbours in the unfiltered cloud,
    which differs from a second query only where an outlier was a neighbour."""
    n = len(points)
    kk = max(k, min_neighbors)
    if n <= kk:
        return np.arange(n)
    d, _ = cKDTree(points).query(points, k=kk + 1)
    keep = d[:, min_neighbors] <= radius if min_neighbors > 0 else np.ones(n, bool)
    m = d[:, 1:k + 1].mean(axis=1)
    mk = m[keep]
    keep &= m <= mk.mean() + std_ratio * mk.std()
    return np.flatnonzero(keep)


def downsample(n: int, n_points: int, rng: np.random.Generator, name: str) -> np.ndarray:
    """Sorted indices of exactly n_points of n; SemkpError if the scan is too small."""
    if n < n_points:
        raise SemkpError(f"synthetic scan '{name}' kept only {n} points after filtering, "
                         f"fewer than n_points={n_points} (lower n_points or raise the "
                         "sensor resolution)")
    return random_subset(n, n_points, rng)


def downsample_keeping(n: int, n_points: int, keep: np.ndarray, rng: np.random.Generator,
                       name: str) -> np.ndarray:
    """Like `downsample`, but the indices `keep` (e.g. the annotated points) are always
    among the n_points returned (sorted)."""
    keep = np.unique(np.asarray(keep, np.int64))
    if n < n_points:
        downsample(n, n_points, rng, name)  # raises the clear error
    others = np.setdiff1d(np.arange(n), keep, assume_unique=True)
    pick = others[random_subset(len(others), n_points - len(keep), rng)]
    return np.sort(np.concatenate([keep, pick]))
