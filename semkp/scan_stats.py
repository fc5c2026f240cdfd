"""Realism statistics of a folder of scans: what the cameras cover, how the points are
shared and spaced, and where the keypoints sit.

These are the numbers that tell a simulated rig from a real one (docs/RIG.md, "What a
real merged scan covers"): a real merged scan ends just below the leg tops, holds no
head, and each side camera's points stay on its own side of the animal. They need only
what every scan of the original layout has (points, camera ids, annotated keypoints),
so the same functions measure a user's real scans, a synthetic preset, the tests and
`experiments/synthetic/REALISM.md`. `python -m semkp.realism`
prints them for one folder beside another.

Frame: metres, x lateral (right side at -x), y along the animal (head toward -y), z up.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from semkp.cameras import CameraLayout
from semkp.scan import KeypointSchema

#: The coverage thresholds of the real-rig table (metres).
BELOW_LEG_TOPS = 0.10      # "points more than 10 cm below the mean leg-top height"
BEYOND_NECK_HIP = 0.20     # "more than 20 cm ahead of the neck / behind the hip"
LOW_Z = -0.75              # "points below z = -0.75 m"
DEEP_Z = -0.90             # "strays below z = -0.9 m": the real scan's far-side glimpses reach -1.04


@dataclass(frozen=True)
class KeypointRoles:
    """Column indices of the keypoint roles the statistics use: leg tops (any name
    containing 'leg'), the left and right ones, and hip / neck (None when the schema
    has no keypoint of that name)."""
    legs: tuple
    left_legs: tuple
    right_legs: tuple
    hip: int | None
    neck: int | None
    leg_pairs: tuple = ()   # (left, right) leg-top columns that mirror each other

    @classmethod
    def of(cls, schema: KeypointSchema) -> "KeypointRoles":
        n = schema.names
        legs = tuple(j for j, s in enumerate(n) if "leg" in s)
        left = tuple(j for j in legs if schema.left_token in n[j])
        right = tuple(j for j in legs if schema.right_token in n[j])
        mirror = {n[j].replace(schema.left_token, schema.right_token): j for j in left}
        pairs = tuple((mirror[n[r]], r) for r in right if n[r] in mirror)
        return cls(legs=legs, left_legs=left, right_legs=right,
                   hip=n.index("hip") if "hip" in n else None,
                   neck=n.index("neck") if "neck" in n else None, leg_pairs=pairs)


def leg_top_height(keypoints: np.ndarray, roles: KeypointRoles) -> float:
    """Mean z of the leg-top keypoints (m). keypoints (m,3)."""
    return float(keypoints[list(roles.legs), 2].mean())


def midline_x(keypoints: np.ndarray, roles: KeypointRoles, y: np.ndarray) -> np.ndarray:
    """x of the animal's midline at each y (m): the line, in the horizontal plane, through
    the mid-points of its left-right leg-top pairs (fore pair and hind pair), so it turns
    with the animal. keypoints (m,3), y (n,) -> (n,).

    One x for the whole scan (the leg tops' mean x) is the same line for an animal
    standing square in the race, but for a yawed one it is not the animal's midline: at
    7 degrees of yaw the back's top near the spine at the head and rump ends lies up to
    10 cm across it, and the own-side share fell with |yaw| (60 synthetic scans: 99.1 %
    below 4 degrees, 97.8 % above 9; with this line 99.1-99.3 % at every yaw). Pairs are
    matched by mirroring: left leg `j` with the right leg whose name is `j`'s with the
    left token replaced. With fewer than two pairs, or pairs at one y, the midline is
    the pairs' mean x (a line along the race)."""
    y = np.asarray(y, dtype=np.float64)
    mids = np.array([0.5 * (keypoints[l, :2] + keypoints[r, :2]) for l, r in roles.leg_pairs],
                    dtype=np.float64).reshape(-1, 2)
    if len(mids) == 0:
        x0 = 0.5 * float(keypoints[list(roles.left_legs), 0].mean()
                         + keypoints[list(roles.right_legs), 0].mean())
        return np.full(y.shape, x0)
    my = mids[:, 1] - mids[:, 1].mean()
    if len(mids) < 2 or float(np.sum(my * my)) < 1e-12:
        return np.full(y.shape, float(mids[:, 0].mean()))
    slope = float(np.sum(my * (mids[:, 0] - mids[:, 0].mean())) / np.sum(my * my))
    return mids[:, 0].mean() + slope * (y - mids[:, 1].mean())


def scan_coverage(points: np.ndarray, camera: np.ndarray, keypoints: np.ndarray,
                  roles: KeypointRoles, layout: CameraLayout) -> dict:
    """The coverage quantities of one scan (a dict of floats; shares in [0, 1]).

    points (n,3) m, camera (n,) ids, keypoints (m,3) m (annotated, schema order).
    - legtop_minus_p1z: mean leg-top height minus the cloud's 1st percentile of z (m)
    - below_legtops: share of points more than 10 cm below the mean leg-top height
    - below_low_z: share of points below z -0.75 m
    - ahead_of_neck / behind_hip: share more than 20 cm ahead of the neck along -y /
      behind the hip along +y (nan without such keypoints)
    - own_side: share of the side cameras' points on their camera's side of the
      animal's midline (`midline_x`: it turns with the animal); lower_z_min / lower_z_max: z range of the lower rows' points
    - far_glimpses: number of the lower rows' points below z -0.75 m on their camera's
      far side of the midline (what a lower row sees of the far legs under the brisket)
    - below_deep: number of points below z -0.9 m
    """
    z = points[:, 2]
    leg_z = leg_top_height(keypoints, roles)
    out = {"legtop_minus_p1z": leg_z - float(np.percentile(z, 1)),
           "below_legtops": float(np.mean(z < leg_z - BELOW_LEG_TOPS)),
           "below_low_z": float(np.mean(z < LOW_Z)),
           "ahead_of_neck": float("nan"), "behind_hip": float("nan")}
    if roles.neck is not None:
        out["ahead_of_neck"] = float(np.mean(points[:, 1] < keypoints[roles.neck, 1]
                                             - BEYOND_NECK_HIP))
    if roles.hip is not None:
        out["behind_hip"] = float(np.mean(points[:, 1] > keypoints[roles.hip, 1]
                                          + BEYOND_NECK_HIP))
    known = np.isin(camera, layout.ids)
    side = np.zeros(len(camera), np.int64)
    side[known] = layout.side(camera[known])
    row = np.full(len(camera), -1, np.int64)
    row[known] = layout.row(camera[known])
    on_side = side != 0
    # > 0 on the camera's own side of the midline, < 0 past it, 0 for the top camera
    across = side * (points[:, 0] - midline_x(keypoints, roles, points[:, 1]))
    out["own_side"] = (float(np.mean(across[on_side] > 0)) if on_side.any() else float("nan"))
    lower = row == 0
    out["lower_z_min"] = float(z[lower].min()) if lower.any() else float("nan")
    out["lower_z_max"] = float(z[lower].max()) if lower.any() else float("nan")
    out["far_glimpses"] = float(np.sum(lower & (across < 0) & (z < LOW_Z)))
    out["below_deep"] = float(np.sum(z < DEEP_Z))
    return out


def scan_shape(points: np.ndarray, camera: np.ndarray, keypoints: np.ndarray,
               roles: KeypointRoles, layout: CameraLayout) -> dict:
    """Shares, spacing, extent and keypoint geometry of one scan.

    - top_share / upper_share / lower_share: mean point share per camera of each kind
    - cameras: number of cameras present; nn_median / nn_p90: nearest-neighbour
      spacing (m); extent (3,) bounding-box size (m); z_min / z_max (m)
    - leg_left_right, leg_fore_hind, hip_neck (m): mean spacings of the keypoints;
      legs_below_hip_neck (m): mean height of hip and neck above the mean leg top
    """
    n = len(points)
    present, counts = np.unique(camera, return_counts=True)
    share = dict(zip(present.tolist(), (counts / n).tolist()))
    kind = lambda row: [share.get(i, 0.0) for name, ids in layout.rows.items()
                        for i in ids if name.endswith(row)]
    d, _ = cKDTree(points).query(points, k=2)
    kp = keypoints
    out = {"top_share": float(np.mean(kind("top"))), "upper_share": float(np.mean(kind("upper"))),
           "lower_share": float(np.mean(kind("lower"))), "cameras": int(len(present)),
           "nn_median": float(np.median(d[:, 1])), "nn_p90": float(np.percentile(d[:, 1], 90)),
           "extent": np.ptp(points, axis=0).tolist(),
           "z_min": float(points[:, 2].min()), "z_max": float(points[:, 2].max())}
    L, R = list(roles.left_legs), list(roles.right_legs)
    if len(L) == len(R) == 2 and roles.hip is not None and roles.neck is not None:
        # pairs by position along the body: the fore leg of a side has the lower y
        Lf, Lh = sorted(L, key=lambda j: kp[j, 1])
        Rf, Rh = sorted(R, key=lambda j: kp[j, 1])
        out["leg_left_right"] = float(0.5 * (np.linalg.norm(kp[Lf] - kp[Rf])
                                             + np.linalg.norm(kp[Lh] - kp[Rh])))
        out["leg_fore_hind"] = float(0.5 * (np.linalg.norm(kp[Lf] - kp[Lh])
                                            + np.linalg.norm(kp[Rf] - kp[Rh])))
        out["hip_neck"] = float(np.linalg.norm(kp[roles.hip] - kp[roles.neck]))
        out["legs_below_hip_neck"] = float(kp[[roles.hip, roles.neck], 2].mean()
                                           - kp[list(roles.legs), 2].mean())
    return out


def scan_stats(points: np.ndarray, camera: np.ndarray, keypoints: np.ndarray,
               schema: KeypointSchema, layout: CameraLayout | None = None) -> dict:
    """Every statistic of one scan: `scan_coverage` and `scan_shape` merged."""
    layout = layout or CameraLayout.default()
    roles = KeypointRoles.of(schema)
    points = np.asarray(points, np.float64)
    keypoints = np.asarray(keypoints, np.float64)
    camera = np.asarray(camera, np.int64)
    return {**scan_coverage(points, camera, keypoints, roles, layout),
            **scan_shape(points, camera, keypoints, roles, layout)}


def summarize(stats: list[dict]) -> dict:
    """Per statistic over scans: {"mean", "min", "max"} (the extent per axis: lists).
    nan values (a scan without that keypoint) are left out of the summary."""
    out = {}
    for key in stats[0]:
        a = np.array([s[key] for s in stats], np.float64)
        if a.ndim == 1:
            a = a[np.isfinite(a)]
            if a.size == 0:
                continue
            out[key] = {"mean": float(a.mean()), "min": float(a.min()), "max": float(a.max())}
        else:
            out[key] = {"mean": a.mean(0).tolist(), "min": a.min(0).tolist(),
                        "max": a.max(0).tolist()}
    out["n_scans"] = len(stats)
    return out
