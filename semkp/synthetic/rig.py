"""The 17-camera D435 rig: intrinsics, nominal poses, and per-cohort calibration.

Camera ids (the `label` of every point):
    0..3   right side (-x), lower row, front (-y) to back
    4..7   right side, upper row
    8..11  left side (+x), lower row
    12..15 left side, upper row
    16     top camera
Camera frame: x right, y down, z forward (optical axis), metres; a pose (R, t) maps
camera to rig coordinates, p_rig = R p_cam + t.

The rig is rebuilt for every data collection, so each cohort has its own *true* poses
(the nominal ones perturbed once, seeded by the cohort); scans are rendered from the
true poses and merged with the nominal ones, which leaves each cohort its own few-mm
registration error between cameras (RIG.md).
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from semkp.synthetic.config import RigConfig, SensorConfig

N_CAMERAS = 17
TOP_CAMERA = 16
CALIBRATION_STREAM = 0xCA11B  # seed stream of the cohort calibration (not an animal index)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole depth intrinsics in pixels."""
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def d435(cls, s: SensorConfig) -> "Intrinsics":
        """The D435 depth mode scaled to the configured resolution (f = focal_848 at
        848 px wide, principal point at the image centre)."""
        f = s.focal_848 * s.width / 848.0
        return cls(s.width, s.height, f, f, (s.width - 1) / 2.0, (s.height - 1) / 2.0)

    def rays(self) -> np.ndarray:
        """Per-pixel ray directions in the camera frame with unit z, (H*W, 3) row-major;
        depth z times this vector is the camera-frame point."""
        u, v = np.meshgrid(np.arange(self.width), np.arange(self.height))
        d = np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy,
                      np.ones(u.shape)], axis=-1)
        return d.reshape(-1, 3)


@dataclass(frozen=True)
class Rig:
    """Poses (17,3,3) rotations and (17,3) translations; `side` (17,) -1 right,
    +1 left, 0 top; `row` (17,) 0 lower, 1 upper, 2 top."""
    R: np.ndarray
    t: np.ndarray
    side: np.ndarray
    row: np.ndarray


@dataclass(frozen=True)
class Calibration:
    """A cohort's rig: `true` renders the scans, `nominal` merges them."""
    cohort: str
    nominal: Rig
    true: Rig


def look_rotation(forward: np.ndarray, down: np.ndarray) -> np.ndarray:
    """Camera rotation (columns x, y, z in rig coordinates) for an optical axis
    `forward` and an image 'down' direction (made orthogonal to it)."""
    z = forward / np.linalg.norm(forward)
    y = down - (down @ z) * z
    y /= np.linalg.norm(y)
    return np.stack([np.cross(y, z), y, z], axis=1)


def nominal_rig(r: RigConfig) -> Rig:
    """The rig as designed: two rows of four cameras on each side of the race, aimed
    across it (lower row level, upper row pitched down), and one camera above the
    race looking down with the image's long (87 deg) axis along the race, so it sees a
    strip of the back about 1.3 m long (RIG.md)."""
    R, t, side, row = [], [], [], []
    ys = r.center_y + r.camera_spacing * (np.arange(4) - 1.5)
    for s in (-1.0, 1.0):                                   # right (-x), then left
        for rr, z, pitch in ((0, r.lower_z, r.lower_pitch), (1, r.upper_z, r.upper_pitch)):
            a = np.radians(pitch)
            fwd = np.array([-s * np.cos(a), 0.0, -np.sin(a)])  # toward the race centre
            rot = look_rotation(fwd, np.array([0.0, 0.0, -1.0]))
            for y in ys:
                R.append(rot)
                t.append([r.race_center_x + s * r.side_x, y, z])
                side.append(s)
                row.append(rr)
    R.append(look_rotation(np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0])))
    t.append([r.race_center_x, r.top_y, r.top_z])
    side.append(0.0)
    row.append(2)
    return Rig(np.array(R), np.array(t, float), np.array(side), np.array(row))


def _rotvec_matrix(w: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation vectors (k,3) radians -> matrices (k,3,3)."""
    th = np.linalg.norm(w, axis=1)[:, None, None]
    k = w / np.maximum(th[:, :, 0], 1e-15)
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K = K - K.transpose(0, 2, 1)
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def cohort_seed(seed: int, cohort: str) -> list[int]:
    """Seed words of a cohort: independent of other cohorts and of the animal count."""
    return [int(seed), zlib.crc32(cohort.encode())]


def cohort_calibration(r: RigConfig, seed: int, cohort: str) -> Calibration:
    """True poses = nominal poses perturbed once for this cohort (rotation about the
    camera centre, sd `calibration_rotation` degrees per axis, and a translation, sd
    `calibration_translation` m per axis)."""
    nom = nominal_rig(r)
    rng = np.random.default_rng(cohort_seed(seed, cohort) + [CALIBRATION_STREAM])
    w = rng.normal(0.0, np.radians(r.calibration_rotation), (N_CAMERAS, 3))
    dt = rng.normal(0.0, r.calibration_translation, (N_CAMERAS, 3))
    true = Rig(_rotvec_matrix(w) @ nom.R, nom.t + dt, nom.side, nom.row)
    return Calibration(cohort, nom, true)
