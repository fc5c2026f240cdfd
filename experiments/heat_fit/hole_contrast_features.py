"""Exploration (validation scans only): per input of a validation cache (cache_validation.py),
the adopted fit X and the free-peak fit Xf at the checkpoint's radius, the points within
2-20 cm of X, and the share of 8 angular sectors (in the nearby points' plane) holding points
within 6 cm: the features of hole_contrast_grid.py.

    python experiments/heat_fit/hole_contrast_features.py CKPT CACHE.pkl FEATURES.pkl
"""
import pickle, sys
from dataclasses import replace
import numpy as np, torch
torch.set_num_threads(1)
from semkp.inference import load_model
from semkp.shape.decode import find_candidates, fit_searched, search
OCC = "drop_keypoint 2 cameras"
ck, cache, out = sys.argv[1:4]
dec = load_model(ck).decoder
s = dec.settings; s0 = replace(s, shape_refine=0.0)
rows = pickle.load(open(cache, "rb"))
data = []
for key, scored, truth, heat, pts in rows:
    if key not in ("clean", OCC, "row right_lower", "row left_lower"): continue
    h = heat.float()
    c = find_candidates(h, pts, s0); d = search(c, dec.model, s0)
    X = fit_searched(h, pts, d.keypoints, d.placed, s.heat_fit, "local")
    Xf = fit_searched(h, pts, d.keypoints, d.placed, s.heat_fit, "free")
    P = pts.double().numpy()
    D = np.sqrt(((P[None] - X[:, None]) ** 2).sum(-1))
    f = {f"c{int(r*100)}": (D <= r).sum(1) for r in (0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.10, 0.12, 0.15, 0.20)}
    # sector coverage: in the plane of the nearby points, 8 sectors within 8 cm
    cov = []
    for j in range(len(X)):
        q = P[D[j] <= 0.15] - X[j]
        if len(q) < 5: cov.append(0.0); continue
        _, _, vt = np.linalg.svd(q - q.mean(0), full_matrices=False)
        u = q @ vt[:2].T; r = np.hypot(u[:, 0], u[:, 1]); a = np.arctan2(u[:, 1], u[:, 0])
        inner = r <= 0.06
        sec = np.floor((a + np.pi) / (2 * np.pi) * 8).astype(int) % 8
        cov.append(len(np.unique(sec[inner])) / 8.0)
    f["cov"] = np.array(cov)
    data.append(dict(key=key, scored=scored, truth=truth, X=X, Xf=Xf, **f))
pickle.dump(data, open(out, "wb"))
print(len(data))
