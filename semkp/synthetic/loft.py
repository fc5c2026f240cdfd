"""Lofted tubes: closed surfaces swept through superellipse cross-sections.

Every body part is one such tube; overlapping closed tubes make a surface that is
"watertight enough" for ray casting (only the first hit counts, so the hidden inner
walls never show).
"""
from __future__ import annotations

import numpy as np


def superellipse(n_around: int, exponent: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit superellipse |c|^p + |s|^p = 1 sampled at n_around angles.

    Returns (c, s), each (n_around,). Angles are 2 pi k / n, so for even n the set is
    mirror-symmetric in c (theta -> pi - theta), which keeps left/right exact."""
    th = 2.0 * np.pi * np.arange(n_around) / n_around
    c, s = np.cos(th), np.sin(th)
    e = 2.0 / exponent
    return np.sign(c) * np.abs(c) ** e, np.sign(s) * np.abs(s) ** e


def tube(centres: np.ndarray, u: np.ndarray, v: np.ndarray, a: np.ndarray, b: np.ndarray,
         n_around: int = 24, exponent: float = 2.0,
         taper_top: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A closed tube through S sections.

    centres (S,3) section centres; u, v (S,3) unit section axes (u lateral, v "up");
    a, b (S,) half-extents along u and v (metres); `taper_top` narrows the u extent on
    the +v half (a back narrower than the ribs). The ends are closed by a fan to the end
    centres. Returns vertices (S*n_around + 2, 3) float64 and faces (F, 3) int64."""
    centres = np.asarray(centres, float)
    S = centres.shape[0]
    c, s = superellipse(n_around, exponent)
    width = 1.0 - taper_top * np.clip(s, 0.0, None)          # (n,)
    cu = (a[:, None] * (c * width)[None, :])[..., None] * u[:, None, :]
    sv = (b[:, None] * s[None, :])[..., None] * v[:, None, :]
    ring = centres[:, None, :] + cu + sv                       # (S, n, 3)
    verts = np.concatenate([ring.reshape(-1, 3), centres[:1], centres[-1:]], axis=0)
    k = np.arange(n_around)
    k1 = (k + 1) % n_around
    rows = np.arange(S - 1)[:, None] * n_around
    q0, q1 = rows + k[None], rows + k1[None]                   # (S-1, n)
    q2, q3 = q0 + n_around, q1 + n_around
    side = np.concatenate([np.stack([q0, q1, q3], -1).reshape(-1, 3),
                           np.stack([q0, q3, q2], -1).reshape(-1, 3)])
    first, last = S * n_around, S * n_around + 1
    cap0 = np.stack([np.full(n_around, first), k1, k], -1)
    cap1 = np.stack([np.full(n_around, last), (S - 1) * n_around + k,
                     (S - 1) * n_around + k1], -1)
    return verts, np.concatenate([side, cap0, cap1]).astype(np.int64)


def path_frames(points: np.ndarray, up: np.ndarray = np.array([1.0, 0.0, 0.0])
                ) -> tuple[np.ndarray, np.ndarray]:
    """Section axes along a polyline (S,3): u is `up` made perpendicular to the local
    tangent, v = tangent x u. `up` must not be parallel to the path anywhere.
    Returns u, v, each (S,3)."""
    t = np.gradient(points, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    u = up[None, :] - (t @ up)[:, None] * t
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(t, u)
    return u, v


def resample_polyline(knots: np.ndarray, radii: np.ndarray, n: int
                      ) -> tuple[np.ndarray, np.ndarray]:
    """n points evenly spaced by arc length along a polyline (K,3), with radii (K, r)
    interpolated linearly. Returns points (n,3) and radii (n, r)."""
    seg = np.linalg.norm(np.diff(knots, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.linspace(0.0, s[-1], n)
    pts = np.stack([np.interp(q, s, knots[:, i]) for i in range(3)], axis=1)
    rad = np.stack([np.interp(q, s, radii[:, i]) for i in range(radii.shape[1])], axis=1)
    return pts, rad
