"""Augmentations of where the cloud ends (not the paper's): strays and a cut below the legs.

Real merged scans end just below the leg tops, with ~0.4 % of their points further down
(flying pixels, glimpses of the far side under the belly; docs/RIG.md). A model trained
on clouds that always end at the same place can learn to read a leg top off the cloud's
lower edge, and then follows a stray down (measured: a leg top 40 cm low). Two parts of
the aug config, applied after the paper's augmentations and their target update:

- `strays`: semkp.augment.below_legs.add_strays with a share drawn uniformly in
  [0, max_share] of the scan's points; the added points lie off the animal, so their
  target heat is 0 for every keypoint.
- `cut`: with probability `prob`, every point below (mean leg-top height - depth) is
  removed, depth uniform in `depth` (metres); keypoint points are always kept; the
  kept points keep their targets (the geodesics were computed on the whole surface).

Both draw from the generator they are given (semkp.data gives them their own stream per
sample), and a disabled part draws nothing.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from semkp.augment.params import check_config
from semkp.augment.below_legs import add_strays, cut_mask
from semkp.scan import CATTLE, KeypointSchema, Scan


def augment_cloud_end(scan: Scan, target: np.ndarray, rng: np.random.Generator,
                      cfg: Mapping | None, schema: KeypointSchema = CATTLE
                      ) -> tuple[Scan, np.ndarray]:
    """(scan, target (n, m)) -> the same with the enabled cloud-end parts applied (cut,
    then strays). Nothing is drawn and the inputs come back as they are when both are off."""
    p = check_config(cfg)
    cut, strays = p["cut"], p["strays"]
    if cut["enabled"] and rng.random() < float(cut["prob"]):
        keep = cut_mask(scan, rng.uniform(*cut["depth"]), schema)
        scan, target = scan.select(keep), target[keep]
    if strays["enabled"]:
        n0 = scan.n
        scan = add_strays(scan, rng.uniform(0.0, float(strays["max_share"])), rng, schema)
        extra = np.zeros((scan.n - n0, target.shape[1]), dtype=target.dtype)
        target = np.concatenate([target, extra])
    return scan, target
