"""The 17-camera D435 rig: intrinsics, the designed (nominal) poses, and a data
collection's rig as built, calibrated and kicked.

Camera ids (the `label` of every point) come from the camera layout
(conf/cameras/rig17.yaml: the real rig's ids, top camera 9). Camera frame: x right,
y down, z forward (optical axis), metres; a pose (R, t) maps camera to rig
coordinates, p_rig = R p_cam + t.

The rig is rebuilt for every data collection (semkp.synthetic.collection): its true
poses are the nominal ones moved by centimetres and degrees; its calibration finds
them up to a residual of a few mm (the merge uses the calibrated poses, which leaves
the registration error between cameras of docs/RIG.md); a camera kicked during the
collection renders from a moved pose while the merge keeps its calibrated one.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from semkp.cameras import ROWS, CameraLayout
from semkp.errors import SemkpError
from semkp.synthetic.config import RigConfig, SensorConfig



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
    """A data collection's rig. `nominal` is the design; `true` the rig as built for
    this collection (it renders the scans); `merged` the poses its calibration found
    (true plus a residual of a few mm: it merges the scans). A camera kicked after
    calibration renders from `kicked` (id -> Rig row index into kicked_R/kicked_t)
    from scan `kick_from[id]` on, while the merge keeps its calibrated pose."""
    nominal: Rig
    true: Rig
    merged: Rig
    kicked_R: np.ndarray            # (k,3,3) the pose after a kick (== true where none)
    kicked_t: np.ndarray            # (k,3)
    kick_from: np.ndarray           # (k,) int64: first scan index kicked; -1 never

    def render_pose(self, c: int, index: int) -> tuple[np.ndarray, np.ndarray]:
        """(R, t) that camera c renders scan `index` of its collection from."""
        if 0 <= self.kick_from[c] <= index:
            return self.kicked_R[c], self.kicked_t[c]
        return self.true.R[c], self.true.t[c]


def look_rotation(forward: np.ndarray, down: np.ndarray) -> np.ndarray:
    """Camera rotation (columns x, y, z in rig coordinates) for an optical axis
    `forward` and an image 'down' direction (made orthogonal to it)."""
    z = forward / np.linalg.norm(forward)
    y = down - (down @ z) * z
    y /= np.linalg.norm(y)
    return np.stack([np.cross(y, z), y, z], axis=1)


def nominal_rig(r: RigConfig, layout: CameraLayout) -> Rig:
    """The rig as designed: two rows of four cameras on each side of the race, aimed
    across it (lower row level, upper row pitched down), and one camera above the
    race looking down with the image's long (87 deg) axis along the race, so it sees a
    strip of the back about 1.3 m long. Arrays are indexed by camera id: the layout
    (conf/cameras/) says which id sits where; its ids must be 0..k-1."""
    k = layout.n_cameras
    if not np.array_equal(layout.ids, np.arange(k)):
        raise SemkpError(f"camera layout: the generator needs camera ids 0..{k - 1}, got "
                         f"{layout.ids.tolist()}")
    R, t = np.zeros((k, 3, 3)), np.zeros((k, 3))
    side, row = np.zeros(k), np.zeros(k, np.int64)
    for name, ids in layout.rows.items():
        s, rr = ROWS[name]
        if rr == 2:                                          # the top camera(s)
            ys = r.top_y + r.camera_spacing * (np.arange(len(ids)) - (len(ids) - 1) / 2)
            for i, y in zip(ids, ys):
                R[i] = look_rotation(np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0]))
                t[i] = [r.race_center_x, y, r.top_z]
                side[i], row[i] = 0.0, 2
            continue
        z, pitch = (r.lower_z, r.lower_pitch) if rr == 0 else (r.upper_z, r.upper_pitch)
        a = np.radians(pitch)
        fwd = np.array([-s * np.cos(a), 0.0, -np.sin(a)])   # toward the race centre
        rot = look_rotation(fwd, np.array([0.0, 0.0, -1.0]))
        ys = r.center_y + r.camera_spacing * (np.arange(len(ids)) - (len(ids) - 1) / 2)
        for i, y in zip(ids, ys):                            # front (low y) to rear
            R[i], t[i] = rot, [r.race_center_x + s * r.side_x, y, z]
            side[i], row[i] = s, rr
    return Rig(R, t, side, row)


def rotvec_matrix(w: np.ndarray) -> np.ndarray:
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


def perturb(rig: Rig, rng: np.random.Generator, rotation_deg: float, translation: float
            ) -> Rig:
    """Every camera moved once: a rotation about its own centre (i.i.d. normal rotation
    vector, sd `rotation_deg` per axis) and a translation (sd `translation` m per axis).
    Draws 6 numbers per camera whatever the sds are (fixed streams)."""
    k = len(rig.t)
    w = rng.normal(0.0, 1.0, (k, 3)) * np.radians(rotation_deg)
    dt = rng.normal(0.0, 1.0, (k, 3)) * translation
    return Rig(rotvec_matrix(w) @ rig.R, rig.t + dt, rig.side, rig.row)
