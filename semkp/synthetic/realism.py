"""Realism statistics of synthetic scans that need the simulator's ground truth: the
registration error between cameras (from the collection's true and calibrated poses),
the distance from each true (surface) keypoint to the scan, and the frame check. The
coverage, shares, spacing and keypoint geometry, which any folder of scans has, are
semkp.realism's; `scan_stats` returns both."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from semkp import scan_stats as realism
from semkp.scan import CATTLE
from semkp.synthetic.collection import Collection
from semkp.synthetic.generate import SyntheticScan
from semkp.synthetic.rig import Calibration


@dataclass
class ScanStats:
    """One scan. common: semkp.realism.scan_stats of it; snap (6,) distance from each
    true keypoint to the nearest point of the scan, m; dense_snap (6,) the same to the
    filtered cloud before downsampling; registration (k,) error between cameras, m, at
    points seen by two cameras; frame_ok: head -y, right -x, z up; keypoints (6,3) the
    true keypoints."""
    common: dict
    snap: np.ndarray
    dense_snap: np.ndarray
    registration: np.ndarray
    frame_ok: bool
    keypoints: np.ndarray


def registration_errors(points: np.ndarray, camera: np.ndarray, calib: Calibration,
                        radius: float = 0.015) -> np.ndarray:
    """For each point and its nearest point from another camera within `radius` (the
    same surface seen twice), the distance between where the two cameras' merges put
    that surface point: |e_a(p) - e_b(p)| with e_c(p) the displacement that merging
    with the calibrated instead of the true pose causes. Returns (k,) metres."""
    other = np.full(len(points), -1)
    d, j = cKDTree(points).query(points, k=8, distance_upper_bound=radius)
    jj = np.where(np.isfinite(d), j, 0)
    diff = np.isfinite(d) & (camera[jj] != camera[:, None])
    first = np.argmax(diff, axis=1)
    has = diff[np.arange(len(points)), first]
    other[has] = camera[jj[np.arange(len(points)), first]][has]
    idx = np.flatnonzero(has)
    if idx.size == 0:
        return np.zeros(0)

    def displacement(c: np.ndarray, p: np.ndarray) -> np.ndarray:
        # true camera coordinates of p, merged with the calibrated pose, minus p
        q = np.einsum("kji,kj->ki", calib.true.R[c], p - calib.true.t[c])
        return np.einsum("kij,kj->ki", calib.merged.R[c], q) + calib.merged.t[c] - p

    p = points[idx].astype(np.float64)
    return np.linalg.norm(displacement(camera[idx], p) - displacement(other[idx], p), axis=1)


def scan_stats(coll: Collection, scan: SyntheticScan) -> ScanStats:
    pts, cam, kp = scan.points.astype(np.float64), scan.camera, scan.true_keypoints
    snap, _ = cKDTree(pts).query(kp)
    xc = coll.rig.race_center_x
    frame_ok = bool(kp[3, 1] < kp[2, 1]                              # head toward -y
                    and kp[[0, 1], 0].max() < xc < kp[[4, 5], 0].min()  # right at -x
                    and kp[[2, 3], 2].min() > kp[[0, 1, 4, 5], 2].max())  # z up
    return ScanStats(common=realism.scan_stats(pts, cam, scan.keypoints, CATTLE, coll.layout),
                     snap=snap, dense_snap=scan.dense_snap,
                     registration=registration_errors(pts, cam, coll.calib),
                     frame_ok=frame_ok, keypoints=kp)


def summarize(stats: list[ScanStats]) -> dict:
    """Cohort summary: semkp.realism.summarize of the common statistics, plus the
    ground-truth ones."""
    out = realism.summarize([s.common for s in stats])
    snap = np.stack([s.snap for s in stats])
    reg = np.concatenate([s.registration for s in stats])
    out.update({
        "snap_max_per_keypoint": snap.max(axis=0).tolist(),
        "snap_median": float(np.median(snap)), "snap_max": float(snap.max()),
        "snap_under_2cm": float(np.mean(snap < 0.02)),
        "dense_snap_max": float(np.max([s.dense_snap for s in stats])),
        "registration_p50": float(np.percentile(reg, 50)) if reg.size else float("nan"),
        "registration_p95": float(np.percentile(reg, 95)) if reg.size else float("nan"),
        "frame_ok_all": all(s.frame_ok for s in stats),
    })
    return out
