"""Exploration: give a hit keypoint back its full weight where its place kept its points.

    python experiments/occluded_tail/restore_weight.py CKPT VAL.pkl TEST.pkl

VAL and TEST from cache.py (the validation and test scans of one data set). The
missing-camera reading weights a keypoint that lost `missing_free` of its points (by the
rig's camera table, a prior) `missing_hit_weight` in the joint refinement. Where the
cameras that are gone held little of what the scan shows near that keypoint, this pulls
a keypoint that is still seen towards the others. Here a hit keypoint whose fitted place
(before the joint refinement) still has at least `t` times its reference count of points
within 8 cm (heat_fit.SUPPORT_RADIUS; the reference: that keypoint's median over the
clean validation inputs) is weighted 1, as on a complete scan. `t` is chosen on VAL's
occluded keypoints (the lowest RMSE), then TEST is scored at every `t`; the clean inputs
(some of which miss a camera's frame) are scored too, as the rule touches them.
"""
import sys

import numpy as np

from cache import rms
from hole_weight import prepared

TS = (np.inf, 1.0, 0.8, 0.6, 0.5, 0.4, 0.3, 0.25, 0.2, 0.15, 0.1)   # inf: never (the stored decoder)


def score(M, tau, rows, ref, t):
    """-> (occluded RMSE cm, clean RMSE cm) with hit keypoints of support >= t * ref at weight 1."""
    occ, clean = [], []
    for key, j, truth, X, w, hit, sup in rows:
        ww = w if w is None else np.where(hit & (sup >= t * ref), 1.0, w)
        Y = M.map_refine(X, tau, weights=ww)
        if key == "occluded":
            occ.append(np.linalg.norm(Y[j] - truth[j]) * 100)
        else:
            clean.extend(np.linalg.norm(Y - truth, axis=1) * 100)
    return rms(occ), rms(clean)


def main(ck, val_path, test_path):
    M, tau, val, test, ref = prepared(ck, val_path, test_path)
    grid = {t: (score(M, tau, val, ref, t), score(M, tau, test, ref, t)) for t in TS}
    best = min(grid, key=lambda t: grid[t][0][0])
    print("| t | validation occluded / clean RMSE | test occluded / clean RMSE | test x clean |")
    print("|---|---|---|---|")
    for t, ((vo, vc), (to, tc)) in grid.items():
        name = "never" if not np.isfinite(t) else f"{t:g}"
        print(f"| {name} | {vo:.3f} / {vc:.3f} | {to:.3f} / {tc:.3f} | {to / tc:.3f} |"
              + (" chosen" if t == best else ""))


if __name__ == "__main__":
    main(*sys.argv[1:4])
