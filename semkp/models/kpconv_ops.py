"""Neighbourhood ops for KPConv (Thomas et al., ICCV 2019), in numpy/scipy.

They run on CPU in the DataLoader's workers (as KPConv's authors and torch-points3d do),
never inside the network's autograd graph:

- `grid_subsample`: one barycentre per occupied voxel, for a packed batch of clouds.
- `radius_neighbors`: at most `max_neighbors` supports within a radius of each query,
  nearest first, padded with the *shadow index* `len(supports)` (KPConv's convention: the
  network appends a zero feature / far-away point there).
- `nearest_neighbor`: index of the closest support (nearest upsampling).
- `kernel_points`: KPConv's kernel disposition fitted by repulsion, cached.
- `KPConvNeighbourhoods`: the whole pyramid for a batch, `f(points (B, n, 3)) -> dict`.

Batches are *packed*: the B clouds of a level are stacked into one (N_l, 3) array, cloud
by cloud, with `batch (N_l,)` giving each point's cloud. Radius search keeps clouds apart
by shifting cloud b along x by b times a gap larger than any search radius, so one KD-tree
serves the whole batch without a loop over clouds.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

__all__ = [
    "grid_subsample",
    "radius_neighbors",
    "nearest_neighbor",
    "batch_offsets",
    "kernel_points",
    "fit_kernel_points",
    "random_rotation",
    "KPConvNeighbourhoods",
    "calibrate_max_neighbors",
]


# --------------------------------------------------------------------------- grids
def grid_subsample(
    points: np.ndarray, batch: np.ndarray | None, dl: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Barycentre of the points in each occupied cubic cell of side `dl`.

    Cells are aligned on multiples of `dl` (as KPConv's C++ grid subsampling, whose
    origin is `floor(min / dl) * dl`), per cloud: clouds of a packed batch never share a
    cell.

    Args:
        points: (N, 3) metres, any float dtype (computed in float64).
        batch: (N,) int cloud index of each point, or None for one cloud.
        dl: cell side in metres.

    Returns:
        sub: (M, 3) float64 barycentres, ordered by (cloud, cell key): cloud by cloud.
        sub_batch: (M,) int64 cloud of each barycentre.
        inverse: (N,) int64 row of `sub` holding each input point's cell.
    """
    p = np.asarray(points, dtype=np.float64)
    n = p.shape[0]
    b = np.zeros(n, np.int64) if batch is None else np.asarray(batch, dtype=np.int64)
    cell = np.floor(p / dl).astype(np.int64)
    cell -= cell.min(axis=0)  # non-negative, so a mixed-radix key is unique
    dims = cell.max(axis=0) + 1
    nb = int(b.max()) + 1 if n else 1
    # One int64 key per (cloud, cell): a 1-D unique is a plain sort, far faster than
    # np.unique(axis=0) on rows; cloud is the most significant digit so the output
    # comes out packed cloud by cloud.
    if float(nb) * float(np.prod(dims.astype(np.float64))) < 2.0**62:
        key = ((b * dims[0] + cell[:, 0]) * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
        ukey, inverse = np.unique(key, return_inverse=True)
        sub_batch = ukey // int(dims[0] * dims[1] * dims[2])
    else:  # absurd extents (outliers kilometres away): rows are slower but exact
        rows = np.concatenate([b[:, None], cell], axis=1)
        urows, inverse = np.unique(rows, axis=0, return_inverse=True)
        sub_batch = urows[:, 0]
    inverse = inverse.reshape(-1).astype(np.int64)
    m = int(inverse.max()) + 1 if n else 0
    counts = np.bincount(inverse, minlength=m).astype(np.float64)
    sub = np.empty((m, 3), np.float64)
    for k in range(3):  # three bincounts: a loop over axes, not points
        sub[:, k] = np.bincount(inverse, weights=p[:, k], minlength=m) / counts
    return sub, sub_batch.astype(np.int64), inverse


# --------------------------------------------------------------------------- search
def batch_offsets(points: np.ndarray, batch: np.ndarray, gap: float) -> np.ndarray:
    """Per-point x shift (N,) that puts cloud b at b * (widest cloud + gap) metres.

    After the shift, points of different clouds are at least `gap` apart, so any radius
    query with radius < gap (and any nearest-neighbour query of a point lying within
    `gap` of its own cloud) never crosses clouds.
    """
    b = np.asarray(batch, dtype=np.int64)
    nb = int(b.max()) + 1
    xmin = np.full(nb, np.inf)
    xmax = np.full(nb, -np.inf)
    np.minimum.at(xmin, b, points[:, 0])
    np.maximum.at(xmax, b, points[:, 0])
    stride = float(np.max(xmax - xmin)) + gap
    return (np.arange(nb) * stride - xmin)[b]


def _shifted(points: np.ndarray, shift: np.ndarray) -> np.ndarray:
    q = np.array(points, dtype=np.float64, copy=True)
    q[:, 0] += shift
    return q


def _query(tree: cKDTree, queries: np.ndarray, k: int, radius: float, workers: int) -> np.ndarray:
    """cKDTree query returning (Nq, k) int64; misses already carry index tree.n."""
    _, idx = tree.query(queries, k=k, distance_upper_bound=radius, workers=workers)
    return np.asarray(idx, dtype=np.int64).reshape(len(queries), k)


def _nearest(tree: cKDTree, queries: np.ndarray, cell: float, workers: int) -> np.ndarray:
    """(Nq,) int64 nearest barycentre of a grid level built with cells of side `cell`.

    Each query lies in a cell whose barycentre is inside that same cell, so the nearest
    barycentre is closer than the cell diagonal: bounding the search by it prunes the
    tree walk (about 15 % faster) and can never miss.
    """
    _, idx = tree.query(queries, k=1, distance_upper_bound=np.sqrt(3.0) * cell * 1.001, workers=workers)
    return np.asarray(idx, dtype=np.int64)


def radius_neighbors(
    queries: np.ndarray,
    supports: np.ndarray,
    radius: float,
    max_neighbors: int,
    q_batch: np.ndarray | None = None,
    s_batch: np.ndarray | None = None,
    workers: int = 1,
) -> np.ndarray:
    """Up to `max_neighbors` supports strictly within `radius` of each query, nearest first.

    Args:
        queries: (Nq, 3) metres. supports: (Ns, 3) metres.
        radius: metres. max_neighbors: the cap K (the K nearest are kept when more).
        q_batch, s_batch: (Nq,), (Ns,) cloud indices of a packed batch (None: one cloud).
        workers: scipy threads (-1: all cores).

    Returns:
        (Nq, K) int64 indices into supports; empty slots hold the shadow index Ns.
    """
    if q_batch is None or s_batch is None:
        q, s = np.asarray(queries, np.float64), np.asarray(supports, np.float64)
    else:
        gap = 4.0 * radius + 1.0
        both = np.concatenate([supports, queries])
        shift = batch_offsets(both, np.concatenate([s_batch, q_batch]), gap)
        s = _shifted(supports, shift[: len(supports)])
        q = _shifted(queries, shift[len(supports):])
    return _query(cKDTree(s), q, max_neighbors, radius, workers)


def nearest_neighbor(
    queries: np.ndarray,
    supports: np.ndarray,
    q_batch: np.ndarray | None = None,
    s_batch: np.ndarray | None = None,
    workers: int = 1,
) -> np.ndarray:
    """(Nq,) int64 index of the closest support of the same cloud (nearest upsampling)."""
    if q_batch is None or s_batch is None:
        q, s = np.asarray(queries, np.float64), np.asarray(supports, np.float64)
    else:
        both = np.concatenate([supports, queries])
        span = float(np.ptp(both, axis=0).max())
        shift = batch_offsets(both, np.concatenate([s_batch, q_batch]), 4.0 * span + 1.0)
        s = _shifted(supports, shift[: len(supports)])
        q = _shifted(queries, shift[len(supports):])
    _, idx = cKDTree(s).query(q, k=1, workers=workers)
    return np.asarray(idx, dtype=np.int64)


# --------------------------------------------------------------------------- kernels
_KERNEL_MEMO: dict[tuple, np.ndarray] = {}


def fit_kernel_points(
    num_points: int = 15,
    fixed: str = "center",
    ratio: float = 0.66,
    num_candidates: int = 32,
    max_steps: int = 10000,
    seed: int = 0,
) -> tuple[np.ndarray, float]:
    """Kernel disposition in the unit ball by KPConv's repulsion fit (kernel_points.py).

    Points repel each other with a 1/d potential and are pulled to the centre with a
    quadratic one; gradient descent with clipped, decaying steps, run for
    `num_candidates` random starts at once; the start whose final largest gradient is
    smallest wins. Points are then rescaled so their mean radius (centre excluded when
    fixed) is `ratio`, as KPConv does.

    Args:
        num_points: kernel points K (15 in KPConv).
        fixed: "center" (first point pinned at the origin, KPConv's default) or "none".
        ratio: mean distance of the free points to the centre, as a fraction of radius.
        num_candidates, max_steps: optimisation budget. seed: numpy seed of the starts.

    Returns:
        (K, 3) float64 disposition (unit radius) and the winner's final max gradient norm.
    """
    rng = np.random.default_rng(seed)
    c, k = num_candidates, num_points
    # Starts drawn in the shell 0.5 < |x|^2 < 0.9 as KPConv does (rejection sampling).
    pts = rng.uniform(-1.0, 1.0, size=(8 * c * k, 3))
    d2 = (pts**2).sum(1)
    pts = pts[(d2 > 0.5) & (d2 < 0.9)]
    while len(pts) < c * k:  # practically never: ~20 % of the cube lands in the shell
        more = rng.uniform(-1.0, 1.0, size=(8 * c * k, 3))
        d2 = (more**2).sum(1)
        pts = np.concatenate([pts, more[(d2 > 0.5) & (d2 < 0.9)]])
    kp = pts[: c * k].reshape(c, k, 3)
    free = np.ones(k, bool)
    if fixed == "center":
        kp[:, 0] = 0.0
        free[0] = False
    elif fixed != "none":
        raise ValueError(f"fixed must be 'center' or 'none', got {fixed!r}")

    moving_factor, decay, clip, thresh = 1e-2, 0.9995, 0.05, 1e-5
    old = np.zeros((c, k))
    for _ in range(max_steps):  # loop over optimisation steps, all candidates vectorised
        diff = kp[:, :, None, :] - kp[:, None, :, :]  # (c, k, k, 3)
        d2 = (diff**2).sum(-1, keepdims=True)
        # Gradient of the repulsive energy (descending it pushes point i away from j).
        inter = -(diff / (d2**1.5 + 1e-6)).sum(2)
        grad = inter + 10.0 * kp  # + attraction to the centre
        norms = np.sqrt((grad**2).sum(-1))
        if np.max(np.abs(old[:, free] - norms[:, free])) < thresh:
            break
        old = norms
        step = np.minimum(moving_factor * norms, clip)
        step[:, ~free] = 0.0
        kp -= (step / (norms + 1e-6))[..., None] * grad
        moving_factor *= decay
    score = norms[:, free].max(1)
    best = int(np.argmin(score))
    out = kp[best]
    r = np.sqrt((out**2).sum(-1))
    out = out * (ratio / r[free].mean())
    return out, float(score[best])


def _cache_dir(cache_dir: str | Path | None) -> Path:
    if cache_dir is not None:
        return Path(cache_dir)
    root = os.environ.get("SEMKP_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "semkp"
    )
    return Path(root) / "kernels"


def kernel_points(
    num_points: int = 15,
    fixed: str = "center",
    ratio: float = 0.66,
    seed: int = 0,
    cache_dir: str | Path | None = None,
) -> np.ndarray:
    """(K, 3) float64 unit-radius KPConv disposition: fitted once, then cached.

    Memoised in the process and stored as .npy under `cache_dir` (default
    `$SEMKP_CACHE_DIR/kernels` or `~/.cache/semkp/kernels`); the file is written
    atomically so parallel workers never read half a file. Computed, never downloaded;
    a cache that cannot be written is not an error (the fit is deterministic).
    """
    key = (num_points, fixed, round(ratio, 6), seed)
    if key in _KERNEL_MEMO:
        return _KERNEL_MEMO[key].copy()
    tag = hashlib.sha1(repr(key).encode()).hexdigest()[:10]
    path = _cache_dir(cache_dir) / f"k{num_points:03d}_{fixed}_3d_s{seed}_{tag}.npy"
    kp = None
    if path.is_file():
        try:
            kp = np.load(path)
            if kp.shape != (num_points, 3):
                kp = None
        except (OSError, ValueError):
            kp = None
    if kp is None:
        kp, _ = fit_kernel_points(num_points, fixed, ratio, seed=seed)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npy.tmp")
            with os.fdopen(fd, "wb") as fh:
                np.save(fh, kp)
            os.replace(tmp, path)
        except OSError:
            pass
    _KERNEL_MEMO[key] = kp
    return kp.copy()


def random_rotation(seed: int) -> np.ndarray:
    """(3, 3) float64 rotation drawn uniformly (QR of a Gaussian, sign-fixed), seeded."""
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


# --------------------------------------------------------------------------- pyramid
def _as_list(value, n: int, name: str) -> list:
    if isinstance(value, (int, float)):
        return [value] * n
    value = list(value)
    if len(value) != n:
        raise ValueError(f"{name} needs {n} values (one per level), got {len(value)}")
    return value


@dataclass(frozen=True)
class KPConvNeighbourhoods:
    """Picklable `f(points (B, n, 3) float32) -> dict[str, Tensor]` for collate workers.

    Levels l = 0..L-1 have grid side `first_grid * 2**l` (metres) and conv radius
    `conv_radius * grid_l`; `max_neighbors` caps each level's neighbourhoods (one int for
    all levels, or one per level). Keys of the returned dict (CPU tensors, packed batch):

    - `points_l` (N_l, 3) float32 metres: barycentres of level l, cloud by cloud.
    - `batch_l` (N_l,) int64: cloud of each point (sizes vary after subsampling).
    - `neighbors_l` (N_l, K_l) int64: level-l supports within radius_l; shadow = N_l.
    - `pools_l` (N_{l+1}, K_l) int64, l < L-1: level-l supports within radius_l of each
      level-(l+1) point (strided conv / max pool); shadow = N_l.
    - `upsamples_l` (N_l,) int64, l < L-1: nearest level-(l+1) point of each level-l point.
    - `input_upsample` (B * n,) int64: nearest level-0 point of each input point, so the
      network's output covers every input point.

    A frozen dataclass, as the other backbones' precompute objects, so Hydra and the
    DataLoader pass it around by value.
    """

    first_grid: float = 0.02
    num_levels: int = 5
    conv_radius: float = 2.5
    max_neighbors: tuple = 40
    workers: int = 1

    def __post_init__(self):
        caps = tuple(int(k) for k in _as_list(self.max_neighbors, int(self.num_levels), "max_neighbors"))
        object.__setattr__(self, "max_neighbors", caps)
        for name, kind in (("first_grid", float), ("num_levels", int), ("conv_radius", float), ("workers", int)):
            object.__setattr__(self, name, kind(getattr(self, name)))

    def grids(self) -> list[float]:
        """Cell side of each level, metres."""
        return [self.first_grid * 2.0**l for l in range(self.num_levels)]

    def radii(self) -> list[float]:
        """Convolution radius of each level, metres."""
        return [self.conv_radius * g for g in self.grids()]

    def __call__(self, points: np.ndarray) -> dict[str, torch.Tensor]:
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 3 or pts.shape[-1] != 3:
            raise ValueError(f"points must be (B, n, 3), got {pts.shape}")
        bsz, n, _ = pts.shape
        flat = pts.reshape(-1, 3)
        fbatch = np.repeat(np.arange(bsz, dtype=np.int64), n)
        grids, radii = self.grids(), self.radii()

        levels, batches = [], []
        cur, cur_b = flat, fbatch
        for g in grids:
            cur, cur_b, _ = grid_subsample(cur, cur_b, g)
            levels.append(cur)
            batches.append(cur_b)

        # One x shift per cloud for every level: the gap exceeds the largest radius and
        # the largest distance from a point to its nearest coarser barycentre
        # (sqrt(3) * coarsest cell), so no query ever finds another cloud's point.
        gap = 4.0 * max(radii[-1], np.sqrt(3.0) * grids[-1]) + 1.0
        shift = batch_offsets(flat, fbatch, gap) if bsz > 1 else None
        if shift is not None:
            per_cloud = shift[::n]  # the shift is constant within a cloud
            shifted = [_shifted(lv, per_cloud[bt]) for lv, bt in zip(levels, batches)]
            flat_s = _shifted(flat, shift)
        else:
            shifted, flat_s = levels, flat

        w = int(self.workers)
        trees = [cKDTree(p) for p in shifted]
        out: dict[str, torch.Tensor] = {}
        for l in range(self.num_levels):
            out[f"points_{l}"] = torch.from_numpy(levels[l].astype(np.float32))
            out[f"batch_{l}"] = torch.from_numpy(batches[l])
            out[f"neighbors_{l}"] = torch.from_numpy(
                _query(trees[l], shifted[l], self.max_neighbors[l], radii[l], w)
            )
            if l + 1 < self.num_levels:
                out[f"pools_{l}"] = torch.from_numpy(
                    _query(trees[l], shifted[l + 1], self.max_neighbors[l], radii[l], w)
                )
                out[f"upsamples_{l}"] = torch.from_numpy(
                    _nearest(trees[l + 1], shifted[l], grids[l + 1], w)
                )
        out["input_upsample"] = torch.from_numpy(_nearest(trees[0], flat_s, grids[0], w))
        return out


def calibrate_max_neighbors(
    clouds,
    first_grid: float = 0.02,
    num_levels: int = 5,
    conv_radius: float = 2.5,
    quantile: float = 0.99,
    ceiling: int = 128,
) -> list[int]:
    """Per-level neighbour caps that leave `quantile` of the neighbourhoods uncut.

    KPConv calibrates its limits the same way on the training set. `clouds`: an iterable
    of (n_i, 3) arrays in metres (a few training scans suffice); counts above `ceiling`
    are clipped (a cap that high would mean the grid is too fine for the radius).
    Returns one int per level, for `max_neighbors`.
    """
    pre = KPConvNeighbourhoods(first_grid, num_levels, conv_radius, ceiling)
    counts: list[list[np.ndarray]] = [[] for _ in range(num_levels)]
    for cloud in clouds:  # a loop over scans (sizes may differ), not points
        out = pre(np.asarray(cloud, dtype=np.float32)[None])
        for l in range(num_levels):
            nb = out[f"neighbors_{l}"].numpy()
            counts[l].append((nb < nb.shape[0]).sum(1))
    return [int(np.ceil(np.quantile(np.concatenate(c), quantile))) for c in counts]
