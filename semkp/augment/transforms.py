"""The per-transform pieces of the paper's augmentations (semkp.augment), vectorised.

This module holds the transforms `semkp.augment.apply` is made of: batched Rodrigues
rotations (`rodrigues`), the per-camera calibration noise as an affine map
(`camera_affine`) with its camera-row lookup (`camera_rows`), the float32 row-wise and
single affine maps (`_affine_rows`, `_linear`) and the target update
|T p - T k| - |p - k| (`target_update`). The 3x3 matrices of the geometric augmentation
(T's factors) are in semkp.augment.params, with the parameters they are made of: this
module reads the parameters, the parameters import nothing from here. The speed notes
above `semkp.augment.pipeline.target_config` explain the float32, keypoint-major layout.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from semkp.augment.params import AugmentParams


def rodrigues(rotvecs: np.ndarray) -> np.ndarray:
    """Rotation matrices (C,3,3) from rotation vectors (C,3) (axis * angle, rad), batched:
    R = I + sin(a) K + (1 - cos(a)) K^2 with K the cross-product matrix of the unit axis."""
    r = np.asarray(rotvecs, dtype=np.float64).reshape(-1, 3)
    angle = np.linalg.norm(r, axis=1)
    axis = r / np.where(angle > 0, angle, 1.0)[:, None]  # angle 0: K = 0, R = I
    x, y, z = axis.T
    zero = np.zeros_like(x)
    K = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=1).reshape(-1, 3, 3)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


# ----------------------------------------------------------------------------- applying
def camera_affine(points: np.ndarray, camera: np.ndarray, params: AugmentParams
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-point calibration noise as an affine map p -> A[row] p + b[row].

    points (n,3) metres, camera (n,) ids. Returns A (C+1,3,3), b (C+1,3) float64 and
    row (n,) index into them; row C is the identity, for cameras without parameters.
    Each camera's rotation is about the centroid c of its points:
    p' = R (p - c) + c + t = R p + (c - R c + t).
    """
    rk = np.fromiter(params.rotations.keys(), np.int64, len(params.rotations))
    tk = np.fromiter(params.translations.keys(), np.int64, len(params.translations))
    ids = np.union1d(rk, tk)
    C = ids.size
    rv = np.zeros((C, 3))
    tr = np.zeros((C, 3))
    if rk.size:
        rv[np.searchsorted(ids, rk)] = np.stack(list(params.rotations.values()))
    if tk.size:
        tr[np.searchsorted(ids, tk)] = np.stack(list(params.translations.values()))
    row = camera_rows(ids, camera)
    counts = np.bincount(row, minlength=C + 1)[:C]
    # per axis: bincount wants 1-d weights, and (n,3)-shaped reductions are slow
    sums = np.stack([np.bincount(row, weights=points[:, a], minlength=C + 1)[:C]
                     for a in range(3)], axis=1)
    cent = sums / np.maximum(counts, 1)[:, None]
    R = rodrigues(rv)
    A = np.concatenate([R, np.eye(3)[None]], axis=0)
    b = np.concatenate([cent - np.einsum("cij,cj->ci", R, cent) + tr, np.zeros((1, 3))], axis=0)
    return A, b, row


def camera_rows(ids: np.ndarray, camera: np.ndarray) -> np.ndarray:
    """Row of each point's camera in the sorted id list `ids` (C,), (n,) int64; C where
    the camera is not listed. A lookup table when ids are small (they are camera
    numbers), else a binary search (10x slower)."""
    C = ids.size
    if C == 0:
        return np.zeros(camera.shape[0], np.int64)
    lo, hi = int(min(ids[0], camera.min(initial=0))), int(max(ids[-1], camera.max(initial=0)))
    if lo >= 0 and hi < 1 << 16:
        lut = np.full(hi + 1, C, np.int64)
        lut[ids] = np.arange(C)
        return np.take(lut, camera)
    row = np.minimum(np.searchsorted(ids, camera), C - 1)
    return np.where(ids[row] == camera, row, C)


def _affine_rows(Ar: np.ndarray, br: np.ndarray | None, x: np.ndarray) -> np.ndarray:
    """Row-wise affine map: x (n,3) -> Ar x + br with Ar (n,9) (row-major 3x3 per row)
    and br (n,3) or None; (n,3) float32. Per output coordinate on (n,) columns: numpy's
    batched 3x3 einsum/matmul is several times slower here."""
    x = np.asarray(x, dtype=np.float32)
    out = np.empty((x.shape[0], 3), np.float32)
    for i in range(3):  # the 3 output coordinates
        c = Ar[:, 3 * i] * x[:, 0]
        c += Ar[:, 3 * i + 1] * x[:, 1]
        c += Ar[:, 3 * i + 2] * x[:, 2]
        if br is not None:
            c += br[:, i]
        out[:, i] = c
    return out


def _linear(M: np.ndarray, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """x (n,3) -> x M^T + t for one 3x3 M, (n,3) float32 (see _affine_rows)."""
    x = np.asarray(x, dtype=np.float32)
    out = np.empty((x.shape[0], 3), np.float32)
    for i in range(3):  # the 3 output coordinates
        out[:, i] = (np.float32(t[i]) + np.float32(M[i, 0]) * x[:, 0]
                     + np.float32(M[i, 1]) * x[:, 1] + np.float32(M[i, 2]) * x[:, 2])
    return out


def target_update(points: np.ndarray, sources: np.ndarray, T: np.ndarray,
                  out: np.ndarray | None = None) -> np.ndarray:
    """|T p_i - T k_j| - |p_i - k_j| for points p (n,3) and sources k (m,3), metres.

    Returns (m,n) float32, keypoint-major (see the speed notes); with `out` (m,n) given,
    the update is ADDED to it in place (Dg -> Dg*) and `out` is returned. Rows of T with
    several entries are formed from the per-axis differences first; then the differences
    are squared in place, and a row of T with a single entry (the paper's T has two,
    sx f and sz) reuses that axis's square.
    """
    p = np.asarray(points, dtype=np.float32)
    k = np.asarray(sources, dtype=np.float32)
    m, n = k.shape[0], p.shape[0]
    T = np.asarray(T, dtype=np.float64)
    nz = [np.flatnonzero(T[i]) for i in range(3)]
    D = np.empty((3, m, n), np.float32)  # per-axis differences p_i - k_j
    for a in range(3):  # the 3 axes
        np.subtract(p[:, a][None, :], k[:, a][:, None], out=D[a])
    d1sq = np.zeros((m, n), np.float32)  # |T (p_i - k_j)|^2
    tmp = np.empty((m, n), np.float32)
    for i in range(3):  # rows of T that mix axes, while D still holds differences
        if nz[i].size > 1:
            np.multiply(D[nz[i][0]], np.float32(T[i, nz[i][0]]), out=tmp)
            for a in nz[i][1:]:
                tmp += np.float32(T[i, a]) * D[a]
            np.square(tmp, out=tmp)
            d1sq += tmp
    np.square(D, out=D)
    d0 = np.add(D[0], D[1], out=tmp)
    d0 += D[2]
    np.sqrt(d0, out=d0)  # |p_i - k_j|
    for i in range(3):  # rows of T with a single entry
        if nz[i].size == 1:
            a = nz[i][0]
            np.multiply(D[a], np.float32(T[i, a] ** 2), out=D[a])
            d1sq += D[a]
    np.sqrt(d1sq, out=d1sq)
    d1sq -= d0
    if out is None:
        return d1sq
    out += d1sq
    return out
