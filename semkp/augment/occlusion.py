"""Keypoint-targeted occlusion (not the paper's): a keypoint's main cameras dropped.

The paper's camera dropout removes each camera with probability 1 - keep_prob (0.05), on
its own. A keypoint is seen mostly by two cameras, so a training sample in which both of
them are missing comes up in about 0.25 % of the samples per keypoint: the network has
hardly ever had to place a keypoint whose neighbourhood is gone, yet a rig loses exactly
that when a camera's frames go missing, or a camera is blocked (the race's rails, a
handler). With probability `prob` this part picks one keypoint j uniformly and drops the
k cameras that hold the most points within `radius` (m) of it, k drawn uniformly from
`cameras` (the robustness fault `drop_keypoint` drops them in the same order: it calls
`main_cameras`).

The kept points keep their targets: the geodesic distances were computed on the whole
surface, so the hottest kept points are the rim of the hole nearest the keypoint, and
the heats around it still say how far the keypoint is (what the heat fit of
semkp.shape reads). The dropped keypoint's vertex goes with its camera
(keypoint_index -1; its annotated coordinate stays).

It is applied after the paper's augmentations and their target update (so the keypoint
is where the deformed animal has it) and before the cloud-end parts, and it draws from
its own generator (semkp.data gives it a stream of its own per sample): switched on, it
changes no other part's draw, so a run with it and one without are paired.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from semkp.augment.params import check_config
from semkp.augment.transforms import camera_rows
from semkp.scan import Scan


def camera_counts(points: np.ndarray, camera: np.ndarray, centre: np.ndarray, radius: float,
                  ids: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(ids (C,) the cameras, sorted: np.unique(camera) unless given; counts (C,) int64:
    each one's points of `points` (n, 3) within `radius` (m) of `centre` (3,))."""
    ids = np.unique(camera) if ids is None else ids
    near = ((points - np.asarray(centre, dtype=points.dtype)) ** 2).sum(1) <= radius * radius
    return ids, np.bincount(camera_rows(ids, camera)[near], minlength=ids.size)[:ids.size]


def rank_cameras(ids: np.ndarray, counts: np.ndarray, k: int) -> list[int]:
    """The k ids of the highest counts, most first (ties: the lower id); only counts > 0."""
    order = np.lexsort((ids, -counts))  # most points first, then the lower id
    return [int(ids[i]) for i in order[:k] if counts[i] > 0]


def main_cameras(points: np.ndarray, camera: np.ndarray, centre: np.ndarray, k: int,
                 radius: float) -> list[int]:
    """The k cameras holding the most of `points` (n, 3) within `radius` (m) of `centre`
    (3,), most first (ties: the lower id); only cameras with at least one such point."""
    return rank_cameras(*camera_counts(points, camera, centre, radius), k)


def draw_occlusion(scan: Scan, rng: np.random.Generator, part: Mapping
                   ) -> tuple[int, list[int]] | None:
    """(keypoint j, camera ids to drop) for one sample, or None (not drawn, or nothing to
    drop without emptying the scan). Draws, in order: the coin (prob), j, k."""
    if rng.random() >= float(part["prob"]):
        return None
    j = int(rng.integers(scan.m))
    k = int(rng.choice(np.asarray(part["cameras"], dtype=np.int64)))
    present, counts = camera_counts(scan.points, scan.camera, scan.keypoints[j], float(part["radius"]))
    ids = rank_cameras(present, counts, k)
    if not ids or len(ids) >= present.size:
        return None  # never drop every camera
    return j, ids


def occlusion_rows(scan: Scan, rng: np.random.Generator, part: Mapping) -> np.ndarray | None:
    """The rows (k,) int64 of `scan` left once the drawn keypoint's main cameras are
    dropped (draw_occlusion with `part`, the config's occlusion entry), or None when
    nothing is drawn."""
    drawn = draw_occlusion(scan, rng, part)
    if drawn is None:
        return None
    ids = np.unique(np.asarray(drawn[1], dtype=np.int64))  # camera_rows wants them sorted
    return np.flatnonzero(camera_rows(ids, scan.camera) == ids.size)


def augment_occlusion(scan: Scan, target: np.ndarray, rng: np.random.Generator,
                      cfg: Mapping | None) -> tuple[Scan, np.ndarray]:
    """(scan, target (n, m)) -> the same without the drawn keypoint's main cameras'
    points. Nothing is drawn and the inputs come back as they are when the part is off."""
    part = check_config(cfg)["occlusion"]
    if not part["enabled"]:
        return scan, target
    keep = occlusion_rows(scan, rng, part)
    if keep is None:
        return scan, target
    return scan.select(keep), target[keep]

