"""Samplings and neighbourhood searches for point-cloud backbones, vectorised.

Two implementations of the same three operations:

* NumPy/SciPy (`farthest_point_sample`, `ball_query`, `three_nn`): one cloud at a time,
  FPS in C++ (`fpsample`), searches in a KD-tree (`scipy.spatial.cKDTree`). These run on
  CPU, where the DataLoader's collate calls them in worker processes, and are the default
  everywhere (see `semkp.models.pointnet2` for the measurements behind that choice).
* PyTorch (`*_torch`): batched, on whatever device the points live on. FPS loops over
  *samples* (never points), each step one vectorised distance update; the searches take
  `torch.cdist` in chunks of centres, so no n x n matrix is ever held at 20000 points.

Conventions: points are metres, indices are int64 and local to one cloud (0..n-1), and a
neighbourhood that has fewer than `nsample` points within the radius is padded with its
nearest point (the centre itself, since centres are a subset of the points searched),
as PointNet++ pads with its first neighbour: duplicates do not change a max-pool.
"""
from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

try:  # optional at import time so that the KD-tree ops stay usable without it
    import fpsample
except ImportError:  # pragma: no cover - fpsample is a declared dependency
    fpsample = None

# Below this many points exact FPS costs well under a millisecond, and it is exact; above,
# the bucket (QuickFPS) variant is 5-20x faster (8192 -> 2048: 5 ms instead of 81 ms).
_BUCKET_FPS_MIN_POINTS = 1024
# Squared-distance floor of the inverse-distance weights: a fine point that coincides with
# a coarse one (every coarse point is one of the fine points) gets weight ~1/eps and
# copies that point's features instead of dividing by zero.
_IDW_EPS = 1e-8


# --------------------------------------------------------------------------- NumPy / SciPy
def farthest_point_sample(points: np.ndarray, k: int, method: str = "auto", start: int = 0) -> np.ndarray:
    """Farthest point sampling of one cloud.

    Args:
        points: (n, 3) float32, metres.
        k: number of samples, 1 <= k <= n.
        method: "exact" (fpsample's vanilla FPS, identical to the textbook algorithm),
            "bucket" (fpsample's QuickFPS, bucket-based on a KD-tree), or "auto" (bucket
            from `_BUCKET_FPS_MIN_POINTS` points up, exact below).
        start: index of the first pick (exact FPS); fixed so that a cloud always gives the
            same sampling. The bucket variant of fpsample 1.0 uses it to seed its search but
            does not return it, and its picks are not exactly FPS's, though they cover the
            cloud as well (tests check the covering radius against exact FPS).

    Returns:
        (k,) int64 indices into `points`, in pick order (so a prefix is itself a sampling).
    """
    n = len(points)
    if not 1 <= k <= n:
        raise ValueError(f"farthest_point_sample: k={k} must be in 1..{n}")
    if k == n:
        return np.arange(n, dtype=np.int64)
    if method == "auto":
        method = "bucket" if n >= _BUCKET_FPS_MIN_POINTS else "exact"
    elif method == "bucket" and n < 64:  # fpsample needs 2**h <= n; exact is instant here
        method = "exact"
    pts = np.ascontiguousarray(points, dtype=np.float32)
    if method == "exact":
        idx = fpsample.fps_sampling(pts, k, start_idx=int(start))
    elif method == "bucket":
        # Tree height from timings on 2048 samples: h=5 is fastest at 8192 points and h=6
        # at 20000 (5 ms and 9 ms); one more level per doubling keeps buckets ~100 points.
        h = int(np.clip(np.floor(np.log2(n)) - 8, 3, 9))
        idx = fpsample.bucket_fps_kdline_sampling(pts, k, h, start_idx=int(start))
    else:
        raise ValueError(f"farthest_point_sample: unknown method {method!r} (exact, bucket, auto)")
    return np.asarray(idx, dtype=np.int64)


def ball_query(points: np.ndarray | cKDTree, centers: np.ndarray, radius: float, nsample: int,
               workers: int = 1) -> np.ndarray:
    """Up to `nsample` nearest points within `radius` of each centre.

    This differs from PointNet++'s CUDA ball query, which takes the first `nsample` points
    *by index* inside the ball: that choice depends on the order of the cloud (validation
    scans come ordered by camera), while the nearest ones do not. With the radii of
    `conf/backbone/pointnet2.yaml` a ball holds about `nsample` points, so the two agree
    on the receptive field.

    Args:
        points: (n, 3) float32 metres, or a cKDTree built on them (reused across radii).
        centers: (s, 3) float32 metres; each must be one of `points` (for the padding).
        radius: metres. nsample: cap on the neighbours per centre.
        workers: threads for the tree query (1 in DataLoader workers, which already run
            in parallel; -1 for all cores).

    Returns:
        (s, nsample) int64 indices into `points`, nearest first; missing neighbours repeat
        the nearest one.
    """
    tree = points if isinstance(points, cKDTree) else cKDTree(points)
    k = min(nsample, tree.n)
    # distance_upper_bound makes the tree prune outside the ball; misses come back as n.
    dist, idx = tree.query(centers, k=k, distance_upper_bound=radius, workers=workers)
    idx = idx.reshape(len(centers), k).astype(np.int64, copy=False)
    miss = idx >= tree.n
    idx = np.where(miss, idx[:, :1], idx)
    if k < nsample:  # fewer points than the cap in the whole cloud
        idx = np.concatenate([idx, np.repeat(idx[:, :1], nsample - k, axis=1)], axis=1)
    return idx


def three_nn(fine: np.ndarray, coarse: np.ndarray | cKDTree, workers: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Three nearest coarse points of every fine point, with inverse-distance weights.

    The weights are 1/d^2, normalised to sum to 1: PointNet++'s interpolation with its
    published p = 2, k = 3 (Qi et al. 2017, eq. 2).

    Args:
        fine: (n, 3) float32 metres, the points to interpolate to.
        coarse: (s, 3) float32 metres (s >= 3) or a cKDTree on them.

    Returns:
        idx (n, 3) int64 into `coarse`, nearest first; weight (n, 3) float32, rows sum to 1.
    """
    tree = coarse if isinstance(coarse, cKDTree) else cKDTree(coarse)
    if tree.n < 3:
        raise ValueError(f"three_nn: needs at least 3 coarse points, got {tree.n}")
    dist, idx = tree.query(fine, k=3, workers=workers)
    return idx.astype(np.int64, copy=False), _idw(dist.astype(np.float64) ** 2)


def _idw(d2):
    """Normalised inverse squared-distance weights (float32) from squared distances."""
    w = 1.0 / (d2 + _IDW_EPS)
    w = w / w.sum(-1, keepdims=True)
    return w.astype(np.float32) if isinstance(w, np.ndarray) else w.float()


# --------------------------------------------------------------------------------- PyTorch
def farthest_point_sample_torch(points: torch.Tensor, k: int, start: int = 0) -> torch.Tensor:
    """Exact farthest point sampling of a batch, on the points' device.

    One vectorised step per sample (k steps, each O(B n)); no n x n matrix.

    Args:
        points: (B, n, 3) float, metres. k: samples per cloud, 1 <= k <= n.
        start: index of the first pick in every cloud.

    Returns:
        (B, k) int64 indices, in pick order.
    """
    b, n, _ = points.shape
    if not 1 <= k <= n:
        raise ValueError(f"farthest_point_sample_torch: k={k} must be in 1..{n}")
    pts = points.detach()
    rows = torch.arange(b, device=pts.device)
    out = torch.empty(b, k, dtype=torch.long, device=pts.device)
    nearest = torch.full((b, n), float("inf"), dtype=pts.dtype, device=pts.device)
    far = torch.full((b,), int(start), dtype=torch.long, device=pts.device)
    for i in range(k):
        out[:, i] = far
        d2 = (pts - pts[rows, far].unsqueeze(1)).square().sum(-1)
        torch.minimum(nearest, d2, out=nearest)
        far = nearest.argmax(-1)  # first maximum on ties, like numpy
    return out


# Distance-block budget of the PyTorch searches: 2**24 floats (64 MiB) at a time.
_BLOCK = 1 << 24


def _chunked_knn(points: torch.Tensor, queries: torch.Tensor, k: int, chunk: int | None):
    """k nearest `points` of each query, squared distances ascending; (B, q, k) each.

    Chunks over queries bound the distance block to (B, chunk, n) floats; chunk=None
    sizes it to `_BLOCK`.
    """
    b, n, _ = points.shape
    if chunk is None:
        chunk = max(1, _BLOCK // max(1, b * n))
    d_out, i_out = [], []
    for q0 in range(0, queries.shape[1], chunk):
        # donot_use_mm: the matrix-multiply form loses the small distances to cancellation
        d = torch.cdist(queries[:, q0:q0 + chunk], points,
                        compute_mode="donot_use_mm_for_euclid_dist")
        dk, ik = d.topk(k, dim=-1, largest=False, sorted=True)
        d_out.append(dk.square())
        i_out.append(ik)
    return torch.cat(d_out, 1), torch.cat(i_out, 1)


def ball_query_torch(points: torch.Tensor, centers: torch.Tensor, radius: float, nsample: int,
                     chunk: int | None = None) -> torch.Tensor:
    """Batched `ball_query` on the points' device (same semantics and padding).

    Args:
        points: (B, n, 3) metres. centers: (B, s, 3) metres, each one of `points`.
        radius: metres. nsample: cap. chunk: centres per distance block (None: 64 MiB).

    Returns:
        (B, s, nsample) int64 indices into `points`, nearest first.
    """
    pts, ctr = points.detach(), centers.detach()
    k = min(nsample, pts.shape[1])
    d2, idx = _chunked_knn(pts, ctr, k, chunk)
    idx = torch.where(d2 > radius * radius, idx[..., :1], idx)
    if k < nsample:
        idx = torch.cat([idx, idx[..., :1].expand(-1, -1, nsample - k)], -1)
    return idx


def three_nn_torch(fine: torch.Tensor, coarse: torch.Tensor, chunk: int | None = None):
    """Batched `three_nn` on the points' device.

    Args:
        fine: (B, n, 3) metres. coarse: (B, s, 3) metres, s >= 3. chunk: fine points per block (None: 64 MiB).

    Returns:
        idx (B, n, 3) int64 into `coarse`; weight (B, n, 3) float32, rows sum to 1.
    """
    if coarse.shape[1] < 3:
        raise ValueError(f"three_nn_torch: needs at least 3 coarse points, got {coarse.shape[1]}")
    d2, idx = _chunked_knn(coarse.detach(), fine.detach(), 3, chunk)
    return idx, _idw(d2.double())


def gather(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Per-cloud row gather: out[b, ...] = x[b, idx[b, ...]].

    Args:
        x: (B, n, C). idx: (B, ...) int64 in 0..n-1.

    Returns:
        (B, ..., C). One flat `index_select` (its backward is one `index_add`), cheaper
        than `torch.gather` with an index expanded over the channels.
    """
    b, n, c = x.shape
    offset = (torch.arange(b, device=idx.device) * n).view(b, *([1] * (idx.dim() - 1)))
    flat = (idx + offset).reshape(-1)
    return x.reshape(b * n, c).index_select(0, flat).view(*idx.shape, c)
