"""Exploration (validation scans only): the look-alikes of lookalike_nms_grid.py, decoded
with the shape weight w up to 3, with and without the heat fit (the checkpoint's radius)
and the joint refinement (its tau), at mode suppression 8 cm (the default) and 4 cm.

    python experiments/shape_decoder/lookalike_weights.py CKPT CACHE.pkl

Printed: RMSE (cm) over the 27 look-alike scans and per keypoint (right rear leg, right
front leg, hip, neck, left front leg, left rear leg).
"""
import pickle, sys, numpy as np, torch
from dataclasses import replace
from scipy.spatial import cKDTree
from semkp.inference import load_model
from semkp.shape.decode import decode_scan, find_candidates, search
torch.set_num_threads(1)
ck, cache = sys.argv[1:3]
dec = load_model(ck).decoder
rows = [r for r in pickle.load(open(cache, "rb")) if r[0] == "clean"]
D, HOT = 0.12, 1.1
delta = np.zeros((6, 3)); delta[[0, 5], 1] = D; delta[[1, 4], 1] = -D; delta[3, 2] = D
def lookalike(h, p):
    out = h.clone(); tree = cKDTree(p.numpy())
    for j in range(6):
        if delta[j].any():
            nearest = torch.from_numpy(tree.query(p.numpy() - delta[j], k=1)[1])
            out[:, j] = torch.maximum(h[:, j], (h[nearest, j] * HOT).clamp(max=1.0))
    return out
L = [(t, lookalike(h.float(), p), p) for k, sc, t, h, p in rows]
for nms in (0.08, 0.04):
    for w in (0.1, 0.3, 1.0, 3.0):
        for fit in (0.0, dec.settings.heat_fit):
            for tau in (0.0, dec.settings.shape_refine):
                s = replace(dec.settings, nms_radius=nms, weight=w, heat_fit=fit, shape_refine=tau)
                e = np.stack([np.linalg.norm(decode_scan(h, p, dec.model, s).keypoints - t, axis=1) for t, h, p in L]) * 100
                print(f"look-alike nms {nms:g} w {w:g} fit {fit:g} tau {tau:g}: rmse {np.sqrt((e**2).mean()):.2f} per kp {np.round(np.sqrt((e**2).mean(0)), 1)}", flush=True)
