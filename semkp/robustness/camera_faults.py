"""The camera-level edits of the rig's faults (semkp.robustness.faults) and the affected-keypoint rule.

This module holds what the camera faults (drop_random, drop_keypoint, kick, row,
recalibrated) do to one scan: dropping cameras (`drop_cameras`), moving them rigidly
through the augmentation's calibration noise (`move_cameras`), the per-camera point
counts near each keypoint (`neighbourhood_counts`) behind `keypoint_cameras` and the
affected rule `affected_by` (AFFECTED_RADIUS, AFFECTED_SHARE), a random direction for
`kick` (`random_unit`), and recalibration: the per-camera draws (`recalibration`,
RECALIBRATION_SIGMAS), a measured residual (`read_residual`) and the registration error
they cause (`registration_error`). The exact definitions are in semkp.robustness.faults' docstring.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from semkp.augment import AugmentParams, camera_affine, camera_rows
from semkp.augment.occlusion import camera_counts, main_cameras
from semkp.errors import SemkpError
from semkp.scan import Scan

#: Affected keypoints of a camera fault: the faulted cameras held at least SHARE of the
#: clean points within RADIUS (m) of the keypoint.
AFFECTED_RADIUS = 0.10
AFFECTED_SHARE = 0.25

#: Per-camera residual of `recalibrated`: rotation vector sigma (rad) and translation
#: sigma (m) per axis. Derived on the tiny synthetic scans (17 cameras, 2048 points): with
#: translation alone the error between two cameras at a shared point is |t_a - t_b|, a
#: Maxwell variable of scale sqrt(2) sigma_t whose p95 is 3.95 sigma_t (7 mm alone:
#: sigma_t = 1.77 mm; measured 6.9 mm); the rotation adds omega x (p - c), with lever arms
#: |p - c| to the camera's point centroid of 0.21-0.47 m (quartiles, median 0.32 m).
#: Half the variance from each at a 0.3 m lever arm gives sigma_t = 1.25 mm and
#: sigma_r = 1.25 mm / 0.3 m = 0.0042 rad (0.24 deg). Measured with `registration_error`
#: on the 4 tiny test scans, 20 draws each (29340 overlap points): p95 7.0 mm, median 3.6 mm.
RECALIBRATION_SIGMAS = {"rotation_sigma": 0.0042, "translation_sigma": 0.00125}


# ----------------------------------------------------------------------------- helpers
def drop_cameras(scan: Scan, ids: Sequence[int]) -> Scan:
    """The scan without the points of cameras `ids` (augment's dropout: `Scan.select`).
    Keypoint coordinates stay; a dropped keypoint vertex gets index -1."""
    ids = np.unique(np.asarray(list(ids), np.int64))
    if ids.size == 0:
        return scan
    return scan.select(camera_rows(ids, scan.camera) == ids.size)


def move_cameras(scan: Scan, rotations: Mapping[int, np.ndarray],
                 translations: Mapping[int, np.ndarray]) -> Scan:
    """Each listed camera's points moved rigidly, p -> R (p - c) + c + t, with R the
    rotation of its rotation vector (rad), c the centroid of its points and t (m): the
    calibration noise of `semkp.augment` (camera_affine). Keypoints do not move."""
    params = AugmentParams(rotations=dict(rotations), translations=dict(translations))
    A, b, row = camera_affine(scan.points.astype(np.float64), scan.camera, params)
    p = scan.points.astype(np.float64)
    q = np.einsum("nij,nj->ni", A[row], p) + b[row]
    return scan.replace(points=q.astype(np.float32), geodesic=None, normals=None)


def neighbourhood_counts(scan: Scan, radius: float = AFFECTED_RADIUS
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Points within `radius` (m) of each annotated keypoint, per camera.

    Returns (ids (C,) the scan's camera ids sorted, counts (m, C) int64)."""
    ids = np.unique(scan.camera)
    # training's occlusion augmentation counts with the same rule (camera_counts)
    counts = np.stack([camera_counts(scan.points, scan.camera, c, radius, ids)[1]
                       for c in scan.keypoints])  # loop over the m keypoints
    return ids, counts


def keypoint_cameras(scan: Scan, j: int, k: int, radius: float = AFFECTED_RADIUS) -> list[int]:
    """The k cameras holding the most points within `radius` of keypoint j (ties: the
    lower id); only cameras with at least one such point."""
    # the one ranking, shared with training's occlusion augmentation
    return main_cameras(scan.points, scan.camera, scan.keypoints[j], k, radius)


def affected_by(scan: Scan, cameras: Sequence[int], radius: float = AFFECTED_RADIUS,
                share: float = AFFECTED_SHARE) -> np.ndarray:
    """(m,) bool: keypoints for which `cameras` held >= share of the points within
    radius (m) of the keypoint in `scan` (the clean scan)."""
    ids, counts = neighbourhood_counts(scan, radius)
    total = counts.sum(1)
    mine = counts[:, np.isin(ids, np.asarray(list(cameras), np.int64))].sum(1)
    return (total > 0) & (mine >= share * np.maximum(total, 1))


def random_unit(rng: np.random.Generator) -> np.ndarray:
    """A direction uniform on the sphere, (3,)."""
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)

# ----------------------------------------------------------------------------- recalibrated
def read_residual(path: str | Path) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """A measured per-camera calibration residual: JSON {"cameras": {"ID": {"rotation":
    [rx, ry, rz] rad (rotation vector), "translation": [tx, ty, tz] m}}}."""
    path = Path(path).expanduser()
    try:
        raw = json.loads(path.read_text())
        cams = raw["cameras"]
        out = {int(k): (np.asarray(v["rotation"], np.float64).reshape(3),
                        np.asarray(v["translation"], np.float64).reshape(3))
               for k, v in cams.items()}
    except FileNotFoundError:
        raise SemkpError("calibration residual file not found", path) from None
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        raise SemkpError("calibration residual: expected JSON {\"cameras\": {\"ID\": "
                         "{\"rotation\": [3 rad], \"translation\": [3 m]}}} "
                         f"({type(e).__name__}: {e})", path) from None
    if not all(np.isfinite(r).all() and np.isfinite(t).all() for r, t in out.values()):
        raise SemkpError("calibration residual holds NaN or inf", path)
    return out


def recalibration(rng: np.random.Generator, cameras: Sequence[int],
                  rotation_sigma: float = RECALIBRATION_SIGMAS["rotation_sigma"],
                  translation_sigma: float = RECALIBRATION_SIGMAS["translation_sigma"]
                  ) -> tuple[dict, dict]:
    """Per-camera (rotations, translations) for `recalibrated`: i.i.d. normal rotation
    vector (rad) and translation (m) components, in the order of the sorted ids."""
    ids = np.unique(np.asarray(list(cameras), np.int64))
    rot = rng.normal(size=(ids.size, 3)) * rotation_sigma
    tr = rng.normal(size=(ids.size, 3)) * translation_sigma
    return dict(zip(ids.tolist(), rot)), dict(zip(ids.tolist(), tr))


def registration_error(scan: Scan, moved: Scan, max_gap: float = 0.01) -> np.ndarray:
    """Registration error between cameras after a per-camera motion, metres.

    For each point p of `scan` whose nearest point q from ANOTHER camera lies within
    `max_gap` (the overlap of two cameras' views), the error is |(p' - q') - (p - q)|
    with p', q' the same points in `moved` (same rows): how far the two cameras now
    disagree about that piece of surface. Returns the errors of all such points (k,)."""
    from scipy.spatial import cKDTree
    k = 8
    d, nb = cKDTree(scan.points).query(scan.points, k=k + 1)
    other = scan.camera[nb] != scan.camera[:, None]
    other &= d <= max_gap
    first = np.argmax(other, axis=1)
    has = other[np.arange(scan.n), first]
    rows = np.flatnonzero(has)
    q = nb[rows, first[rows]]
    before = scan.points[rows].astype(np.float64) - scan.points[q]
    after = moved.points[rows].astype(np.float64) - moved.points[q]
    return np.linalg.norm(after - before, axis=1)

