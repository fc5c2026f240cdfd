"""Exploration: can a heat fit with the scale and the peak height known (from clean scans)
place an occluded keypoint that the adopted fit leaves on the rim of its hole?

    python experiments/occluded_tail/calibrated.py CKPT CACHE.pkl [REF.pkl]

s_ref (per keypoint: median of |p - truth| / sqrt(-log(h / peak)) over the points within
0.2 m of the truth) and peak_ref (median peak heat) from the clean inputs of REF (default:
CACHE's own). Each occluded keypoint: the points within 0.25 m of the searched keypoint
with heat >= 0.2 peak_ref, x minimising soft-L1(|p - x| - s_ref sqrt(-log(h / peak_ref)))
(scipy, in 3-D), compared with the decoder's answer, alone and through the joint refinement.
"""
import pickle
import sys
from dataclasses import replace

import numpy as np
import torch
from scipy.optimize import least_squares

from cache import occluded, rms
from semkp.inference import load_model
from semkp.shape.decode import decode_scan, find_candidates, search


def refs(cache):
    s_all, pk_all = {}, {}
    for name, key, aff, truth, pts, heat, cam in cache:
        if key != "clean":
            continue
        for j in range(truth.shape[0]):
            h = heat[:, j].astype(np.float64)
            d = np.linalg.norm(pts - truth[j], axis=1)
            pk = h[d < 0.05].max() if (d < 0.05).any() else h.max()
            near = (d < 0.2) & (h > 0.2 * pk) & (d > 0.02)
            r = np.sqrt(-np.log(np.clip(h[near] / pk, 1e-4, 1)))
            s_all.setdefault(j, []).append(np.median(d[near] / np.maximum(r, 1e-3)))
            pk_all.setdefault(j, []).append(pk)
    m = len(s_all)
    return np.array([np.median(s_all[j]) for j in range(m)]), np.array([np.median(pk_all[j]) for j in range(m)])


def main(ck, cache_path, ref_path=None):
    torch.set_num_threads(1)
    dec = load_model(ck).decoder
    M, s = dec.model, dec.settings
    cache = pickle.load(open(cache_path, "rb"))
    s_ref, pk_ref = refs(pickle.load(open(ref_path, "rb")) if ref_path else cache)
    print("s_ref (m)", np.round(s_ref, 3), "peak_ref", np.round(pk_ref, 3))
    out = []
    for name, j, truth, h, p, camj in occluded(cache):
        pts, heat = p.numpy(), h.numpy()
        # the decoder's fitted keypoints before the joint refinement, and its answer from them
        Xf = decode_scan(h, p, M, replace(s, shape_refine=0.0), camj).keypoints
        w = s.refine_weights(s.read_cameras(camj)[1])
        X = M.map_refine(Xf, float(s.shape_refine), weights=w)
        ds = search(find_candidates(h, p, s), M, replace(s, shape_refine=0.0))
        x0 = ds.keypoints[j]
        hj = heat[:, j].astype(np.float64)
        near = (np.linalg.norm(pts - x0, axis=1) < 0.25) & (hj > 0.2 * pk_ref[j])
        P, r = pts[near].astype(np.float64), s_ref[j] * np.sqrt(-np.log(np.clip(hj[near] / pk_ref[j], 1e-4, 1)))
        if len(P) >= 8:
            fit = least_squares(lambda x: np.linalg.norm(P - x, axis=1) - r, x0, loss="soft_l1", f_scale=0.02)
            xc = fit.x if np.linalg.norm(fit.x - x0) < 0.3 else x0
        else:
            xc = x0
        # the decoder with the calibrated fit for j: its fitted keypoints with j replaced, refined
        Xf[j] = xc
        Xr = M.map_refine(Xf, float(s.shape_refine), weights=w)
        e = lambda x: float(np.linalg.norm(x - truth[j]) * 100)
        out.append((e(X[j]), e(xc), e(Xr[j]), e(x0)))
    o = np.array(out)
    print(f"{len(o)} occluded: decoder {rms(o[:, 0]):.3f}, calibrated fit alone {rms(o[:, 1]):.3f}, "
          f"calibrated + refinement {rms(o[:, 2]):.3f}, searched {rms(o[:, 3]):.3f} cm")
    tail = o[:, 0] > 8
    print(f"the decoder's {tail.sum()} beyond 8 cm: decoder {rms(o[tail, 0]):.2f}, calibrated + refinement {rms(o[tail, 2]):.2f}; "
          f"the rest: {rms(o[~tail, 0]):.2f} -> {rms(o[~tail, 2]):.2f}")


if __name__ == "__main__":
    main(*sys.argv[1:])
