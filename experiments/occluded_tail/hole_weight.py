"""Exploration: pull a hit keypoint to the others only where it sits in a hole.

    python experiments/occluded_tail/hole_weight.py CKPT VAL.pkl TEST.pkl

VAL and TEST from cache.py (the validation and test scans of one data set). A keypoint the
missing-camera reading reads as hit keeps the checkpoint's weight, unless the points
within 8 cm of its fitted place (heat_fit.SUPPORT_RADIUS; before the joint refinement)
number fewer than `t` times that keypoint's median over the clean validation inputs; then
its observation is weighted `w` in the joint refinement (ShapeModel.map_refine), so the
other five and the herd's shape place it. (t, w) is chosen on VAL's occluded keypoints
(the lowest RMSE), then TEST is scored at every (t, w) and at the choice. Clean inputs
decode as stored (no camera is missing).
"""
import pickle
import sys
from dataclasses import replace

import numpy as np
import torch

from cache import rms
from semkp.inference import load_model
from semkp.shape.decode import decode_scan
from semkp.shape.heat_fit import SUPPORT_RADIUS

TS = (0.0, 0.3, 0.4, 0.5, 0.6, 0.7)   # 0: never (the stored decoder)
WS = (0.3, 0.1, 0.03)


def fitted(dec, rows):
    """Per input: (key, j or None, truth, X fitted unrefined (m, 3), the stored weights (m,)
    (None where nothing is missing), hit (m,) bool, support (m,))."""
    M, s = dec.model, dec.settings
    out = []
    for name, key, aff, truth, pts, heat, cam in rows:
        h, p, c = torch.from_numpy(heat.astype(np.float32)), torch.from_numpy(pts), cam.astype(np.int64)
        X = decode_scan(h, p, M, replace(s, shape_refine=0.0), c).keypoints
        _, loss = s.read_cameras(c)
        w = s.refine_weights(loss)   # None on a clean input (nothing missing); only occluded ones are scored
        hit = np.zeros(len(X), bool) if loss is None else (loss >= s.missing_free) & (loss < s.missing_alone)
        sup = (np.linalg.norm(pts[None] - X[:, None], axis=-1) < SUPPORT_RADIUS).sum(1).astype(float)
        out.append((key, int(np.flatnonzero(aff)[0]) if key == "occluded" else None, truth, X, w, hit, sup))
    return out


def score(M, tau, rows, ref, t, w_hole):
    e = []
    for key, j, truth, X, w, hit, sup in rows:
        if key != "occluded":
            continue
        ww = np.where(hit & (sup < t * ref), w_hole, w)
        e.append(np.linalg.norm(M.map_refine(X, tau, weights=ww)[j] - truth[j]) * 100)
    return rms(e)


def prepared(ck, val_path, test_path):
    """A checkpoint's decoder and two caches -> (shape model, tau, VAL's and TEST's fitted
    rows, the reference support (m,): each keypoint's median over VAL's clean inputs);
    prints them in a line."""
    torch.set_num_threads(1)
    dec = load_model(ck).decoder
    M, tau = dec.model, float(dec.settings.shape_refine)
    val, test = (fitted(dec, pickle.load(open(p, "rb"))) for p in (val_path, test_path))
    ref = np.median(np.stack([r[6] for r in val if r[0] == "clean"]), 0)
    print(f"{ck}: tau {tau:g}, stored hit weight {dec.settings.missing_hit_weight:g}; reference support {ref}")
    return M, tau, val, test, ref


def main(ck, val_path, test_path):
    M, tau, val, test, ref = prepared(ck, val_path, test_path)
    grid = {(t, w): (score(M, tau, val, ref, t, w), score(M, tau, test, ref, t, w))
            for t in TS for w in (WS if t > 0 else WS[:1])}
    best = min(grid, key=lambda k: grid[k][0])
    print("| t | w | validation occluded RMSE | test occluded RMSE |")
    print("|---|---|---|---|")
    for (t, w), (v, te) in grid.items():
        print(f"| {t:g} | {w:g} | {v:.3f} | {te:.3f} |" + (" chosen" if (t, w) == best else ""))


if __name__ == "__main__":
    main(*sys.argv[1:4])
