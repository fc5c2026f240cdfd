"""Realism statistics of synthetic scans against the real rig (RIG.md): the numbers the
tests check and benchmarks/bench_synthetic.py reports."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from semkp.synthetic.body import rig_transform
from semkp.synthetic.config import GeneratorConfig
from semkp.synthetic.generate import SyntheticScan
from semkp.synthetic.rig import N_CAMERAS, Calibration


@dataclass
class ScanStats:
    """One scan. shares (17,) point share per camera; own_side (17,) share of each
    side camera's points on its own side of the animal's midline (nan for the top);
    extent (3,) bbox size, m; nn_median / nn_p90 m; snap (6,) distance from each true
    (surface) keypoint to the nearest point of the scan, m; dense_snap (6,) the same
    to the filtered cloud before downsampling; registration (k,) error between
    cameras, m, at points seen by two cameras; frame_ok the RIG.md frame (head -y,
    right -x, z up); keypoints (6,3) the true keypoints."""
    shares: np.ndarray
    own_side: np.ndarray
    extent: np.ndarray
    z_range: tuple
    nn_median: float
    nn_p90: float
    snap: np.ndarray
    registration: np.ndarray
    frame_ok: bool
    keypoints: np.ndarray
    dense_snap: np.ndarray


def registration_errors(points: np.ndarray, camera: np.ndarray, calib: Calibration,
                        radius: float = 0.015) -> np.ndarray:
    """For each point and its nearest point from another camera within `radius` (the
    same surface seen twice), the distance between where the two cameras' merges put
    that surface point: |e_a(p) - e_b(p)| with e_c(p) the displacement that using the
    nominal instead of the true pose causes. Returns (k,) metres."""
    other = np.full(len(points), -1)
    tree = cKDTree(points)
    d, j = tree.query(points, k=8, distance_upper_bound=radius)
    jj = np.where(np.isfinite(d), j, 0)
    diff = np.isfinite(d) & (camera[jj] != camera[:, None])
    first = np.argmax(diff, axis=1)
    has = diff[np.arange(len(points)), first]
    other[has] = camera[jj[np.arange(len(points)), first]][has]
    idx = np.flatnonzero(has)
    if idx.size == 0:
        return np.zeros(0)

    def displacement(c: np.ndarray, p: np.ndarray) -> np.ndarray:
        # true camera coordinates of p, merged with the nominal pose, minus p
        q = np.einsum("kji,kj->ki", calib.true.R[c], p - calib.true.t[c])
        return np.einsum("kij,kj->ki", calib.nominal.R[c], q) + calib.nominal.t[c] - p

    p = points[idx].astype(np.float64)
    return np.linalg.norm(displacement(camera[idx], p) - displacement(other[idx], p), axis=1)


def scan_stats(g: GeneratorConfig, calib: Calibration, scan: SyntheticScan) -> ScanStats:
    pts, cam, kp = scan.points.astype(np.float64), scan.camera, scan.true_keypoints
    shares = np.bincount(cam, minlength=N_CAMERAS) / len(pts)
    T = rig_transform(scan.params, g.rig.race_center_x, g.rig.floor_z, g.rig.animal_y)
    local = (pts - T[:3, 3]) @ T[:3, :3]                   # rig -> animal frame
    side = calib.nominal.side
    own = np.full(N_CAMERAS, np.nan)
    for c in range(N_CAMERAS):                             # 17 cameras, each vectorised
        if side[c] != 0 and (cam == c).any():
            own[c] = np.mean(side[c] * local[cam == c, 0] > -0.01)
    d, _ = cKDTree(pts).query(pts, k=2)
    snap, _ = cKDTree(pts).query(kp)
    xc = g.rig.race_center_x
    frame_ok = bool(kp[3, 1] < kp[2, 1]                              # head toward -y
                    and kp[[0, 1], 0].max() < xc < kp[[4, 5], 0].min()  # right at -x
                    and kp[[2, 3], 2].min() > kp[[0, 1, 4, 5], 2].max())  # z up
    return ScanStats(shares=shares, own_side=own, extent=np.ptp(pts, axis=0),
                     z_range=(float(pts[:, 2].min()), float(pts[:, 2].max())),
                     nn_median=float(np.median(d[:, 1])), nn_p90=float(np.percentile(d[:, 1], 90)),
                     snap=snap, registration=registration_errors(pts, cam, calib),
                     frame_ok=frame_ok, keypoints=kp, dense_snap=scan.dense_snap)


def summarize(stats: list[ScanStats]) -> dict:
    """Cohort summary: ranges over scans of every statistic above."""
    sh = np.stack([s.shares for s in stats])
    own = np.stack([s.own_side for s in stats])[:, :16]
    ext = np.stack([s.extent for s in stats])
    snap = np.stack([s.snap for s in stats])
    reg = np.concatenate([s.registration for s in stats])
    kp = np.stack([s.keypoints for s in stats])             # (S,6,3)
    lr = np.linalg.norm(kp[:, [0, 1]] - kp[:, [5, 4]], axis=2)   # rear, front pairs
    fh = np.linalg.norm(kp[:, [1, 4]] - kp[:, [0, 5]], axis=2)   # right, left sides
    hn = np.linalg.norm(kp[:, 2] - kp[:, 3], axis=1)
    drop = kp[:, [2, 3], 2].mean(axis=1)[:, None] - kp[:, [0, 1, 4, 5], 2]
    rng3 = lambda a: (float(a.min()), float(a.mean()), float(a.max()))
    return {
        "n_scans": len(stats),
        "leg_top_left_right": rng3(lr), "leg_top_fore_hind": rng3(fh),
        "hip_neck": rng3(hn), "leg_top_below_hip_neck": rng3(drop),
        "cameras_present_min": int((sh > 0).sum(axis=1).min()),
        "top_share": (float(sh[:, 16].min()), float(sh[:, 16].mean()), float(sh[:, 16].max())),
        "side_share": (float(sh[:, :16].min()), float(sh[:, :16].mean()), float(sh[:, :16].max())),
        "side_share_camera_mean": (float(sh[:, :16].mean(0).min()), float(sh[:, :16].mean(0).max())),
        "lower_share_mean": float(sh[:, [0, 1, 2, 3, 8, 9, 10, 11]].mean()),
        "upper_share_mean": float(sh[:, [4, 5, 6, 7, 12, 13, 14, 15]].mean()),
        "own_side_min": float(np.nanmin(own)), "own_side_mean": float(np.nanmean(own)),
        "extent_min": ext.min(axis=0).tolist(), "extent_mean": ext.mean(axis=0).tolist(),
        "extent_max": ext.max(axis=0).tolist(),
        "z_min_range": (min(s.z_range[0] for s in stats), max(s.z_range[0] for s in stats)),
        "z_max_range": (min(s.z_range[1] for s in stats), max(s.z_range[1] for s in stats)),
        "nn_median": (min(s.nn_median for s in stats), float(np.mean([s.nn_median for s in stats])),
                      max(s.nn_median for s in stats)),
        "nn_p90_mean": float(np.mean([s.nn_p90 for s in stats])),
        "snap_max_per_keypoint": snap.max(axis=0).tolist(),
        "snap_median": float(np.median(snap)), "snap_max": float(snap.max()),
        "snap_under_2cm": float(np.mean(snap < 0.02)),
        "dense_snap_max": float(np.max([s.dense_snap for s in stats])),
        "registration_p50": float(np.percentile(reg, 50)) if reg.size else float("nan"),
        "registration_p95": float(np.percentile(reg, 95)) if reg.size else float("nan"),
        "frame_ok_all": all(s.frame_ok for s in stats),
    }
