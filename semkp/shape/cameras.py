"""Which keypoints a scan's missing cameras saw: the shape decoder's camera reading.

A frame that a camera did not deliver (network traffic, auto-exposure latency) leaves
the merged scan without that camera's points, and a keypoint those points covered sits
in a hole: its heat has lost its support on that side. Every point of a scan carries
the id of the camera that saw it, so the decoder can tell where this happened instead
of guessing it from the heat or the point density (which also thin out on an animal
unlike the training herd, where nothing is missing).

    fit:    clean scans (points (n, 3) m, camera (n,) ids, keypoints (m, 3) m)
              -> the rig's camera ids (C,) and each keypoint's share of its points
                 within SHARE_RADIUS per camera, (m, C), the mean over the scans
    decode: a scan's camera ids (n,) -> each keypoint's expected loss (m,) in [0, 1]:
              the summed shares of the rig's cameras with no point in the scan

The shape decoder (semkp.shape.decode) then reads a keypoint whose loss is at least
`missing_free` with the free-peak heat fit (the local one is pulled to the hole's rim;
a checkpoint whose fit blends the two keeps its blend) and leaves one whose loss is at least `missing_alone` mostly to the shape model in the
joint refinement (its observation weighted `missing_weight`). A scan that holds every
camera of the rig decodes exactly as without the reading.
"""
from __future__ import annotations

from typing import Iterable

import numpy as np

from semkp.augment.occlusion import camera_counts
from semkp.errors import SemkpError

#: Metres: a keypoint's points per camera are counted within this of it (robustness's
#: AFFECTED_RADIUS: the same neighbourhood its camera faults call "affected").
SHARE_RADIUS = 0.10
#: A keypoint whose missing cameras held at least this share of its points is read with
#: the free-peak heat fit (robustness's AFFECTED_SHARE, a quarter).
MISSING_FREE = 0.25
#: ... and one whose missing cameras held at least this share is left to the shape model
#: (a lost lower row takes 0.9 of a leg top's points, a keypoint's two main cameras 0.6:
#: experiments/missing_cameras/share_table.py on the validation scans).
MISSING_ALONE = 0.8
#: Its observation's weight in the joint refinement (its error variance tau / weight).
#: 0.1 gave the lost rows' leg tops the lowest validation error of 0.02, 0.1 and 0.3 for
#: both recipes (experiments/missing_cameras/val_gate_*.txt).
MISSING_WEIGHT = 0.1
#: Camera ids below this are counted by a bincount (a rig has tens of cameras); others
#: by np.unique.
MAX_ID = 1 << 16


def keypoint_camera_counts(points: np.ndarray, camera: np.ndarray, keypoints: np.ndarray,
                           ids: np.ndarray, radius: float = SHARE_RADIUS) -> np.ndarray:
    """points (n, 3) m, camera (n,) ids, keypoints (m, 3) m, ids (C,) sorted
    -> (m, C) float: the points within `radius` of each keypoint, per camera of `ids`
    (a point of a camera not in `ids` is not counted). The count of the occlusion
    augmentation and of robustness's affected rule (semkp.augment.occlusion.camera_counts),
    one keypoint at a time."""
    p = np.asarray(points, np.float64)
    cam = np.asarray(camera, np.int64).reshape(-1)
    ids = np.asarray(ids, np.int64)
    return np.stack([camera_counts(p, cam, c, radius, ids)[1] for c in np.asarray(keypoints, np.float64)]
                    ).astype(np.float64)   # loop over the m keypoints


def fit_shares(scans: Iterable[tuple], radius: float = SHARE_RADIUS) -> tuple[list, list] | None:
    """Clean scans, each (points (n, 3) m, camera (n,) ids, keypoints (m, 3) m) ->
    (ids: the cameras seen in any of them, sorted; share (m, C) as nested lists: each
    keypoint's mean share of its points within `radius` per camera), or None when the
    scans hold fewer than two camera ids (no camera information: ids unknown are 0)."""
    scans = [(np.asarray(p), np.asarray(c, np.int64).reshape(-1), np.asarray(k)) for p, c, k in scans]
    if not scans:
        return None
    ids = np.unique(np.concatenate([c for _, c, _ in scans]))
    if ids.size < 2:
        return None
    shares = []
    for p, c, k in scans:
        counts = keypoint_camera_counts(p, c, k, ids, radius)
        shares.append(counts / np.maximum(counts.sum(1, keepdims=True), 1.0))
    share = np.mean(shares, 0)
    return [int(i) for i in ids], [[float(v) for v in row] for row in share]


def check_shares(ids, share, who: str = "shape decoder") -> None:
    """SemkpError unless ids (C,) are distinct whole numbers, ascending, and share (m, C)
    lies in [0, 1] with rows summing to at most 1 (the keypoint count is checked against
    the heat where a scan is decoded)."""
    if ids is None and share is None:
        return
    if ids is None or share is None:
        raise SemkpError(f"{who}: camera_ids and camera_share go together (one of them is missing)")
    a, s = np.asarray(ids), np.asarray(share, np.float64)
    if a.ndim != 1 or a.size < 2 or not np.all(np.diff(a) > 0) or not np.all(a == np.round(a)):
        raise SemkpError(f"{who}: camera_ids = {list(ids)}, expected two or more distinct ids, ascending")
    if s.ndim != 2 or s.shape[1] != a.size:
        raise SemkpError(f"{who}: camera_share has shape {s.shape}, expected (keypoints, {a.size} cameras)")
    if not (np.all(s >= 0) and np.all(s.sum(1) <= 1 + 1e-6)):
        raise SemkpError(f"{who}: camera_share must hold shares in [0, 1], each keypoint's summing to at most 1")


def missing_mask(ids, camera) -> np.ndarray | None:
    """The rig's ids (C,), a scan's camera ids (n,) -> (C,) bool: the rig's cameras with no
    point in the scan. None where that cannot be read: no ids, a scan with fewer than two
    camera ids (unknown ids are all 0), or one holding an id the rig does not have
    (another rig)."""
    if ids is None or camera is None:
        return None
    c = np.asarray(camera).reshape(-1)
    if c.size and c.dtype.kind in "iu" and 0 <= c.min() and c.max() < MAX_ID:
        present = np.flatnonzero(np.bincount(c))   # ~20x faster than np.unique on a scan
    else:
        present = np.unique(np.asarray(c, np.int64))
    rig = np.asarray(ids, np.int64)
    if present.size < 2 or not np.isin(present, rig).all():
        return None
    return ~np.isin(rig, present)


def camera_rows(camera, batch: int) -> list:
    """A batch's camera ids (B, n) (tensor, array or None) -> B arrays (n,), or B Nones."""
    if camera is None:
        return [None] * batch
    c = camera.detach().cpu().numpy() if hasattr(camera, "detach") else np.asarray(camera)
    c = c.reshape(batch, -1) if c.ndim != 2 else c
    if c.shape[0] != batch:
        raise SemkpError(f"shape decoder: camera ids for {c.shape[0]} scans, the heat has {batch}")
    return list(c)


def read_missing(ids, share, camera) -> tuple[list | None, np.ndarray | None]:
    """The rig's ids (C,), share (m, C), a scan's camera ids (n,) -> (missing, loss): the
    rig's cameras with no point in the scan ([]: none), and each keypoint's summed share
    of them (m,), None when none is missing. (None, None) where the cameras cannot be
    read (missing_mask's None)."""
    mask = missing_mask(ids, camera)
    if mask is None:
        return None, None
    loss = np.asarray(share, np.float64)[:, mask].sum(1) if mask.any() else None
    return [int(i) for i in np.asarray(ids)[mask]], loss


def expected_loss(ids, share, camera) -> np.ndarray | None:
    """read_missing's loss alone: (m,), or None where nothing is missing or can be read."""
    return read_missing(ids, share, camera)[1]
