"""The edits of the region below the leg tops: strays and a cut.

This module holds the two edits that change the region under the body rather than a
camera: `add_strays` (trails of flying pixels and a far-side glimpse appended below and
beside the body, with its STRAY_* constants) and `cut_below` / `cut_mask` (every point
below the leg tops minus a depth removed), and `leg_indices`, the leg-top keypoints both
are measured from. Training's cloud-end augmentation (semkp.augment.cloud_end) draws them
at random; the robustness faults `strays` and `cut` (semkp.robustness.faults, whose
docstring has their exact definitions; the leg tops are their affected keypoints) apply
them at fixed severities. They live here, below both, so that augmentation never imports
the robustness package.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from semkp.errors import SemkpError
from semkp.scan import CATTLE, KeypointSchema, Scan

#: strays: the band below the leg tops the trails start in (m), the points per trail,
#: the trail lengths (m), their angle below the horizontal (deg) and the far-side
#: cluster's share of the added points.
STRAY_SEED_BAND = 0.15
STRAY_POINTS_PER_TRAIL = 8
STRAY_LENGTH = (0.10, 0.60)
STRAY_ELEVATION_DEG = (20.0, 70.0)
STRAY_CLUSTER_SHARE = 0.25


# ----------------------------------------------------------------------------- helpers
def leg_indices(schema: KeypointSchema = CATTLE) -> np.ndarray:
    """Indices of the leg tops: schema names containing "leg". SemkpError if none."""
    legs = np.array([j for j, n in enumerate(schema.names) if "leg" in n], np.int64)
    if legs.size == 0:
        raise SemkpError(f"keypoint schema {list(schema.names)} has no leg keypoint "
                         "(a name containing 'leg'), which strays and cut need")
    return legs



# ----------------------------------------------------------------------------- strays
def add_strays(scan: Scan, fraction: float, rng: np.random.Generator,
               schema: KeypointSchema = CATTLE, side_cameras: Sequence[int] | None = None
               ) -> Scan:
    """round(fraction * n) stray points appended below and beside the body.

    Real scans hold such points (0.4 % of their points lie more than 10 cm below the leg
    tops, some down to the floor, 1.2 m below the back): flying pixels at depth edges,
    which lie along the camera ray behind the edge, and glimpses of the far side under
    the belly. The construction, with z_leg the mean height of the annotated leg tops
    and the floor the lowest point of the scan:
      * trails (3/4 of the points): seeds drawn among the points in the band
        [z_leg - 0.15 m, z_leg] seen by side cameras; from each seed a straight ray
        outward (away from the body's median x, with a small spread along y) and
        downward at 20-70 deg below the horizontal, 0.1-0.6 m long but never below the
        floor; 8 points per trail at uniform distances 1 cm..length along it; each
        point takes its seed's camera id;
      * a far-side glimpse (1/4): one Gaussian cluster (sigma 3 cm across, 8 cm along
        the body, 3 cm in height) under the belly on a random side, 15-35 cm below
        z_leg, with the id of the side camera that sees most of the band on the OTHER
        side (it looks under the animal).
    Every added point lies below z_leg and above the floor. The scan's keypoints and
    keypoint indices are unchanged (the points are appended); geodesic, normals and
    curvature are dropped (the added points have none).
    """
    if not 0 <= fraction < 1:
        raise SemkpError(f"strays: fraction {fraction!r} must be in [0, 1)")
    n_add = int(round(fraction * scan.n))
    if n_add == 0 or scan.n == 0:
        return scan
    pts, cam = scan.points.astype(np.float64), scan.camera
    z_leg = float(scan.keypoints[leg_indices(schema), 2].mean())
    floor = float(pts[:, 2].min())
    cx = float(np.median(pts[:, 0]))
    band = (pts[:, 2] <= z_leg) & (pts[:, 2] >= z_leg - STRAY_SEED_BAND)
    if side_cameras is not None and (band & np.isin(cam, side_cameras)).any():
        band &= np.isin(cam, side_cameras)
    if not band.any():  # a cloud cut above its leg tops: its lowest points
        band = pts[:, 2] <= np.quantile(pts[:, 2], 0.05)
    cand = np.flatnonzero(band)

    n_cluster = int(round(STRAY_CLUSTER_SHARE * n_add))
    n_trail = n_add - n_cluster
    out_p, out_c = [], []
    if n_trail:
        n_trails = -(-n_trail // STRAY_POINTS_PER_TRAIL)
        seeds = rng.choice(cand, n_trails)
        side = np.where(pts[seeds, 0] >= cx, 1.0, -1.0)
        elev = np.radians(rng.uniform(*STRAY_ELEVATION_DEG, n_trails))
        yaw = rng.normal(0.0, 0.15, n_trails)
        dirs = np.stack([side * np.cos(elev) * np.cos(yaw), np.cos(elev) * np.sin(yaw),
                         -np.sin(elev)], axis=1)
        length = rng.uniform(*STRAY_LENGTH, n_trails)
        length = np.maximum(np.minimum(length, (pts[seeds, 2] - floor) / np.sin(elev)), 0.0)
        which = np.arange(n_trail) % n_trails
        s = 0.01 + rng.random(n_trail) * np.maximum(length[which] - 0.01, 0.0)
        s = np.minimum(s, length[which])  # a seed on the floor: its trail stays on it
        p = pts[seeds[which]] + s[:, None] * dirs[which]
        # guarantee "below the leg tops, above the floor" also for a seed at z_leg whose
        # trail was shortened to nothing by the floor
        p[:, 2] = np.clip(p[:, 2], floor, np.nextafter(z_leg, -np.inf))
        out_p.append(p)
        out_c.append(cam[seeds[which]])
    if n_cluster:
        s0 = 1.0 if rng.random() < 0.5 else -1.0
        x5, x95 = np.quantile(pts[:, 0], [0.05, 0.95])
        y25, y75 = np.quantile(pts[:, 1], [0.25, 0.75])
        centre = np.array([cx + s0 * 0.3 * (x95 - x5), rng.uniform(y25, y75),
                           max(z_leg - rng.uniform(0.15, 0.35), floor + 0.02)])
        p = centre + rng.normal(size=(n_cluster, 3)) * [0.03, 0.08, 0.03]
        p[:, 2] = np.clip(p[:, 2], floor, z_leg - 0.01)
        far = cand[np.where(pts[cand, 0] >= cx, 1.0, -1.0) == -s0]
        pool = cam[far] if far.size else cam[cand]
        vals, counts = np.unique(pool, return_counts=True)
        out_p.append(p)
        out_c.append(np.full(n_cluster, vals[np.argmax(counts)], np.int64))
    new_p = np.concatenate([scan.points, np.concatenate(out_p).astype(np.float32)])
    new_c = np.concatenate([cam, np.concatenate(out_c)])
    return scan.replace(points=new_p, camera=new_c, geodesic=None, normals=None,
                        curvature=None)


def cut_mask(scan: Scan, depth: float, schema: KeypointSchema = CATTLE) -> np.ndarray:
    """(n,) bool: the points at or above (mean leg-top height - depth), depth in metres
    (the leg tops are the schema's names containing "leg", at their annotated
    coordinates); keypoint vertices are always kept."""
    z_cut = float(scan.keypoints[leg_indices(schema), 2].mean()) - float(depth)
    keep = scan.points[:, 2] >= z_cut
    kpi = scan.keypoint_index
    keep[kpi[kpi >= 0]] = True
    return keep


def cut_below(scan: Scan, depth: float, schema: KeypointSchema = CATTLE) -> Scan:
    """The scan without every point lower than (mean leg-top height - depth): cut_mask."""
    return scan.select(cut_mask(scan, depth, schema))
