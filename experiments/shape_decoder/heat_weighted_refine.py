"""A heat-weighted joint refinement, on validation scans only: clean and under occlusions.

    python experiments/shape_decoder/heat_weighted_refine.py CKPT CACHE.pkl

The joint refinement (ShapeModel.map_refine) treats every searched keypoint as equally
sure: X = argmin sum_j |X_j - O_j|^2 + tau d2(X). Here each keypoint's term is weighted
by the heat of the place the search chose for it (w_j = heat_j, or sqrt(heat_j); a
placed keypoint has missing_heat), so a keypoint the heat barely supports is left more
to the others and the herd's shape. CKPT's decoder searches each input once (tau 0);
its keypoints, chosen heats and truth are cached in CACHE.pkl (written on the first run)
and refined per variant and tau (ShapeModel.map_refine's `weights`). Inputs:
validation_occlusions.py's (the validation split clean, each keypoint's two main cameras
dropped in turn, each lower row lost; never test scans). Prints the RMSE of the scored keypoints per input kind.
"""
import sys, pickle
from dataclasses import replace
import numpy as np
sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
from semkp.inference import load_model
from semkp.shape.decode import find_candidates, search
from validation_occlusions import inputs, setup

ck, cache = sys.argv[1], sys.argv[2]
pred = load_model(ck)
model = pred.decoder.model
base = replace(pred.decoder.settings, shape_refine=0.0)
try:
    rows = pickle.load(open(cache, "rb"))
except FileNotFoundError:
    opt, faults, files, keys = setup(pred)
    rows = []
    for key, scored, truth, heat, pts in inputs(pred, opt, faults, files):
        c = find_candidates(heat, pts, base)
        d = search(c, model, base)
        h = np.empty(model.m)
        for j in range(model.m):
            if d.placed[j]:
                h[j] = base.missing_heat
            else:
                k = int(np.flatnonzero(np.asarray(c.index[j]) == d.index[j])[0])
                h[j] = np.exp(-c.unary[j][k])
        rows.append((key, scored, truth, d.keypoints, h))
    pickle.dump(rows, open(cache, "wb"))

keys = sorted(set(r[0] for r in rows), key=lambda k: (k != "clean", k))
for mode in ("uniform", "heat", "heat_sqrt"):
    for tau in (5e-4, 1e-3, 2e-3):
        out = []
        for key in keys:
            sq = []
            for k, scored, truth, O, h in rows:
                if k != key: continue
                w = np.ones_like(h) if mode == "uniform" else (h if mode == "heat" else np.sqrt(h))
                X = model.map_refine(O, tau, weights=w)
                e = np.linalg.norm(X - truth, axis=1) * 100
                sq += list(e[scored] ** 2)
            out.append(f"{key}: {np.sqrt(np.mean(sq)):.3f}")
        print(mode, tau, " | ".join(out))
