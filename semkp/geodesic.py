"""Geodesic distances on a point cloud (heat method) and the RBF training targets.

The heat method (Crane et al.) on the tufted intrinsic Laplacian of the cloud
(Sharp & Crane 2020), as potpourri3d's `PointCloudHeatSolver` implements it: one
factorisation per scan, then one cheap solve per keypoint.
"""
from __future__ import annotations

import warnings
from typing import Literal

import numpy as np
import potpourri3d as pp3d
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from semkp.errors import SemkpError

#: Neighbourhood size of geometry-central's point-cloud Laplacian; used to find the
#: pieces of the cloud the heat flow can reach from a source.
LAPLACIAN_K = 30


class UnreachableWarning(UserWarning):
    """Some points lie on pieces of the cloud the heat flow cannot reach."""


def knn(points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """k nearest neighbours of every point (itself first): distances and indices (n, k)."""
    k = min(k, points.shape[0])
    dist, idx = cKDTree(points).query(points, k=k)
    return dist.reshape(len(points), k), idx.reshape(len(points), k)


def components(knn_idx: np.ndarray) -> np.ndarray:
    """Connected-component label (n,) of the symmetrised kNN graph."""
    n, k = knn_idx.shape
    rows = np.repeat(np.arange(n), k)
    graph = csr_matrix((np.ones(n * k, bool), (rows, knn_idx.ravel())), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def normals_and_curvature(points: np.ndarray, knn_idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """PCA normals (n,3) and surface variation lambda_min / sum(lambda) (n,) from the
    neighbourhoods `knn_idx` (n,k). Normals are unoriented (sign arbitrary)."""
    nb = points[knn_idx].astype(np.float64)                 # (n, k, 3)
    nb -= nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb) / max(knn_idx.shape[1], 1)
    evals, evecs = np.linalg.eigh(cov)                      # ascending eigenvalues
    normals = evecs[:, :, 0]
    curvature = evals[:, 0] / np.maximum(evals.sum(axis=1), 1e-30)
    return normals.astype(np.float32), curvature.astype(np.float32)


def geodesic_distances(points: np.ndarray, sources: np.ndarray, t_coef: float = 1.0,
                       knn_idx: np.ndarray | None = None, name: str = "cloud") -> np.ndarray:
    """Heat-method geodesic distance from every point to each source point.

    points (n,3) metres; sources (m,) vertex indices. Returns (n,m) float64 metres.
    The solve runs on the unique points (repeated points, e.g. from padding, would
    make the Laplacian singular) and is mapped back. Points on a piece of the cloud
    not connected to a source (kNN graph, k = LAPLACIAN_K) get the column's largest
    reachable distance, with an UnreachableWarning counting them; never NaN.
    """
    points = np.asarray(points, dtype=np.float64)
    sources = np.asarray(sources, dtype=np.int64).reshape(-1)
    n = points.shape[0]
    if points.ndim != 2 or points.shape[1] != 3:
        raise SemkpError(f"{name}: points must be (n, 3), got {points.shape}")
    if not np.isfinite(points).all():
        raise SemkpError(f"{name}: points contain NaN or inf")
    if sources.size and (sources.min() < 0 or sources.max() >= n):
        raise SemkpError(f"{name}: source index out of range 0..{n - 1}")
    uniq, inverse = np.unique(points, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    if uniq.shape[0] == n:  # no repeats: solve in the caller's order (bit-equal to pp3d's own)
        uniq, inverse = points, np.arange(n)
    if uniq.shape[0] <= LAPLACIAN_K:  # potpourri3d's Laplacian takes LAPLACIAN_K neighbours
        raise SemkpError(f"{name}: {uniq.shape[0]} distinct points, the heat method needs at "
                         f"least {LAPLACIAN_K + 1}")
    if np.linalg.matrix_rank(uniq - uniq.mean(0), tol=1e-9) < 2:
        raise SemkpError(f"{name}: points are collinear, no surface to measure geodesics on")
    if knn_idx is None or uniq.shape[0] != n:
        knn_idx = knn(uniq, LAPLACIAN_K)[1]
    comp = components(knn_idx)
    solver = pp3d.PointCloudHeatSolver(np.ascontiguousarray(uniq), t_coef)
    src_u = inverse[sources]
    d = np.empty((uniq.shape[0], sources.size))
    for j, s in enumerate(src_u):  # one solve per keypoint: the solver has no batched call
        d[:, j] = solver.compute_distance(int(s))
    unreachable = (comp[:, None] != comp[src_u][None, :]) | ~np.isfinite(d)
    if unreachable.any():
        reach_max = np.where(unreachable, -np.inf, d).max(axis=0)
        d = np.where(unreachable, reach_max[None, :], d)
        counts = unreachable[inverse].sum(axis=0)
        warnings.warn(f"{name}: {int(counts.max())} of {n} points unreachable from a keypoint "
                      f"(per keypoint: {counts.tolist()}); set to the column's largest distance",
                      UnreachableWarning, stacklevel=2)
    return d[inverse]


TargetForm = Literal["reference", "paper"]


def rbf(d: np.ndarray, form: TargetForm = "reference", eps: float = 10.0) -> np.ndarray:
    """RBF training target from geodesic distances d (n,m) metres -> (n,m) in (0, 1].

    reference (original implementation): exp(-(eps * d / max_column(d))^2)
    paper (eq. 2):                        exp(-eps * d^2)
    """
    d = np.asarray(d)
    if form == "reference":
        scale = d.max(axis=0, keepdims=True) if d.shape[0] else np.ones((1, d.shape[1]))
        scale = np.where(scale > 0, scale, 1.0)  # a column of zeros stays at heat 1
        return np.exp(-np.square(eps * d / scale))
    if form == "paper":
        return np.exp(-eps * np.square(d))
    raise SemkpError(f"target form '{form}' unknown (use 'reference' or 'paper')")
