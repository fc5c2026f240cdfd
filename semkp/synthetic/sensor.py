"""The D435 depth sensor: one vectorised embree ray cast per camera, then the
artefacts of a real stereo depth camera, then back-projection into the rig frame.

Artefacts (docs/RIG.md): depth noise sigma_z = z^2 s / (f b); flying pixels trailing from
depth edges along the view ray; holes at grazing incidence and in random patches;
no depth nearer than the minimum range; sometimes a whole frame missing.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import trimesh
from embreex import mesh_construction, rtcore_scene

from semkp.synthetic.config import SensorConfig
from semkp.synthetic.rig import Intrinsics


class RayScene:
    """An embree scene of triangle meshes (rig frame, metres), float32 inside. The
    mesh order gives each its geometry id (0 = the first)."""

    def __init__(self, meshes: list[trimesh.Trimesh]):
        self._scene = rtcore_scene.EmbreeScene()
        for mesh in meshes:
            mesh_construction.TriangleMesh(self._scene, np.asarray(mesh.vertices, np.float32),
                                           np.asarray(mesh.faces, np.int32))

    def cast(self, origins: np.ndarray, dirs: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First hits of rays (N,3) with unit dirs (N,3): distance (N,) float64 (inf on a
        miss), |cos| of the incidence angle (N,) (0 on a miss) and the geometry id
        (N,) (-1 on a miss)."""
        o = np.ascontiguousarray(np.broadcast_to(origins, dirs.shape), np.float32)
        res = self._scene.run(o, np.ascontiguousarray(dirs, np.float32), output=1)
        hit = res["primID"] >= 0
        dist = np.where(hit, res["tfar"].astype(np.float64), np.inf)
        ng = res["Ng"].astype(np.float64)
        cos = np.abs(np.einsum("ij,ij->i", ng, dirs)) / np.sqrt(np.maximum(
            np.einsum("ij,ij->i", ng, ng), 1e-30))
        return dist, np.where(hit, cos, 0.0), np.where(hit, res["geomID"], -1)


@lru_cache(maxsize=4)
def _camera_rays(intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Unit-z pixel rays (H*W,3) and their lengths (H*W,)."""
    d = intr.rays()
    return d, np.linalg.norm(d, axis=1)


def _flying_pixels(z: np.ndarray, shape: tuple[int, int], s: SensorConfig,
                   rng: np.random.Generator) -> np.ndarray:
    """Depth (N,) with flying pixels: a foreground pixel next to a depth step (a
    neighbour farther by > edge_jump, or no return at all) is, with probability
    flying_probability, pushed back along its ray by a uniform share of the step
    (capped at flying_max_trail) -- the stereo matcher's mixed disparities."""
    H, W = shape
    img = z.reshape(H, W)
    ok = np.isfinite(img)
    far = np.where(ok, img, 1e3)                             # no return = very far
    pad = np.pad(far, 1, mode="edge")
    nb = np.maximum.reduce([pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]])
    step = np.minimum(nb - far, s.flying_max_trail)
    edge = ok & (step > s.edge_jump)
    fly = edge & (rng.random((H, W)) < s.flying_probability)
    out = img + np.where(fly, rng.random((H, W)) * np.where(fly, step, 0.0), 0.0)
    return out.reshape(-1)


def _patch_mask(shape: tuple[int, int], s: SensorConfig, rng: np.random.Generator
                ) -> np.ndarray:
    """(H*W,) bool, True where a random dropout patch removes the pixel: a smooth
    random field (bilinear upsampling of coarse noise) thresholded at its
    patch_fraction quantile, so patches are blobs of about patch_cell pixels."""
    H, W = shape
    if s.patch_fraction <= 0:
        return np.zeros(H * W, bool)
    cell = max(1.0, s.patch_cell * W / 424.0)
    gh, gw = int(np.ceil(H / cell)) + 2, int(np.ceil(W / cell)) + 2
    coarse = rng.random((gh, gw))
    (r0, r1, fr), (c0, c1, fc) = _bilinear_axis(H, gh), _bilinear_axis(W, gw)
    top = coarse[r0][:, c0] * (1 - fc) + coarse[r0][:, c1] * fc
    bottom = coarse[r1][:, c0] * (1 - fc) + coarse[r1][:, c1] * fc
    field = top * (1 - fr)[:, None] + bottom * fr[:, None]
    return (field <= np.quantile(field, s.patch_fraction)).reshape(-1)


@lru_cache(maxsize=8)
def _bilinear_axis(n: int, g: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bilinear upsampling of g coarse samples to n pixels along one axis: the lower
    and upper coarse indices (n,) and the weight of the upper one (n,)."""
    x = (np.arange(n) + 0.5) * (g - 1) / n
    i0 = np.minimum(np.floor(x).astype(np.int64), g - 2)
    return i0, i0 + 1, x - i0


CULL_BLOCK = 4  # px: block size of the coarse pre-pass


def _near_target(scene: RayScene, intr: Intrinsics, unit: np.ndarray, R: np.ndarray,
                 t: np.ndarray, target_geom: int = 0) -> np.ndarray:
    """(H*W,) bool: pixels worth a full-resolution ray. A coarse pass casts one ray per
    CULL_BLOCK x CULL_BLOCK block; blocks whose ray hits the target geometry (the
    animal), dilated by one block, are kept. The rest would only show the race, which
    the race box removes anyway; this saves about a third of the rays."""
    H, W, b = intr.height, intr.width, CULL_BLOCK
    vs, us = np.arange(b // 2, H, b), np.arange(b // 2, W, b)
    idx = (vs[:, None] * W + us[None, :]).reshape(-1)
    _, _, geom = scene.cast(t, unit[idx] @ R.T)
    blk = (geom == target_geom).reshape(len(vs), len(us))
    pad = np.pad(blk, 1)
    grown = np.zeros_like(blk)
    for dv in range(3):          # 3 x 3 dilation by shifted views (9 array ops)
        for du in range(3):
            grown |= pad[dv:dv + len(vs), du:du + len(us)]
    mask = np.repeat(np.repeat(grown, b, axis=0), b, axis=1)[:H, :W]
    return mask.reshape(-1)


def capture(scene: RayScene, intr: Intrinsics, R_true: np.ndarray, t_true: np.ndarray,
            R_nom: np.ndarray, t_nom: np.ndarray, s: SensorConfig, pixel_dropout: float,
            rng: np.random.Generator, max_depth: float | None = None) -> np.ndarray:
    """One depth frame of one camera as rig-frame points (k,3) float64, metres.

    Rendered from the camera's true pose (R_true (3,3), t_true (3,)); back-projected
    with its calibrated pose (R_nom, t_nom), as the real merge does, which is where the
    collection's registration error comes from. `max_depth` (m along the optical axis,
    default the sensor's max_range) is the front end's depth threshold: what lies
    beyond it is dropped, flying pixels included (tested on the depth before the noise
    is added: the noise is a few mm, far below the margins that matter here)."""
    d_cam, length = _camera_rays(intr)
    unit = d_cam / length[:, None]
    live = _near_target(scene, intr, unit, R_true, t_true)
    dist, cos = np.full(len(unit), np.inf), np.zeros(len(unit))
    dist[live], cos[live], _ = scene.cast(t_true, unit[live] @ R_true.T)
    z = dist / length                                         # depth along the optical axis
    n = z.shape[0]
    # Draw every random array unconditionally (fixed draw count: deterministic streams).
    u_graze, u_drop, noise = rng.random(n), rng.random(n), rng.standard_normal(n)
    if rng.random() < s.missing_frame_probability:
        return np.zeros((0, 3))
    z = _flying_pixels(z, (intr.height, intr.width), s, rng)
    patches = _patch_mask((intr.height, intr.width), s, rng)
    angle = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
    g0, g1 = s.grazing
    keep_p = np.clip((g1 - angle) / (g1 - g0), 0.0, 1.0)     # fades out from g0 to g1
    valid = (np.isfinite(z) & (z >= s.min_range)
             & (z <= (s.max_range if max_depth is None else max_depth))
             & (u_graze < keep_p) & (u_drop >= pixel_dropout) & ~patches)
    zv = z[valid]
    sigma = zv * zv * s.subpixel / (s.noise_focal_px * s.baseline)
    zv = zv + sigma * noise[valid]
    return (d_cam[valid] * zv[:, None]) @ R_nom.T + t_nom
