"""Exploration (validation scans only): where the occluded keypoint's error comes from.

    python experiments/heat_fit/occluded_anatomy.py CKPT CACHE.pkl FEATURES.pkl
    # CACHE from cache_validation.py, FEATURES from support_hybrid.py

For each input with one keypoint's two main cameras dropped: the nearest remaining point's
distance to the true keypoint (how much of a hole there is), the heat near the truth
against the clean input's at the same places (nearest clean point), and the keypoint's
error with the adopted fit (local peak) and the free peak at 0.2 m, both jointly refined
at the checkpoint's tau, beside the same keypoint's error on the clean input. Printed: the error by the hole's size, and its share of the
sum of squares.
"""
import pickle
import sys

import numpy as np
from scipy.spatial import cKDTree

from semkp.inference import load_model

OCC = "drop_keypoint 2 cameras"


def main(ck, cache, feats):
    rows, data = pickle.load(open(cache, "rb")), pickle.load(open(feats, "rb"))
    dec = load_model(ck).decoder
    M, tau = dec.model, dec.settings.shape_refine
    clean = [r for r in rows if r[0] == "clean"]
    clean_fits = [d for d in data if d["key"] == "clean"]
    res, heat_ratio = {"local": [], "free": []}, []
    for r, d in zip(rows, data):
        if d["key"] != OCC:
            continue
        j = int(np.where(d["scored"])[0][0])
        c = next(c for c in clean if np.allclose(c[2], d["truth"]))
        cf = next(cf for cf in clean_fits if np.allclose(cf["truth"], d["truth"]))
        P, H, Pc, Hc = r[4].numpy(), r[3].numpy()[:, j], c[4].numpy(), c[3].numpy()[:, j]
        dist = np.linalg.norm(P - d["truth"][j], axis=1)
        near = dist < 0.15
        _, nn = cKDTree(Pc).query(P[near])
        heat_ratio.append(np.median(H[near] / np.maximum(Hc[nn], 1e-6)))
        for lab, X, Xc in (("local", d["X"], cf["X"]), ("free", d["Xfree0.2"], cf["Xfree0.2"])):
            e = np.linalg.norm(M.map_refine(X, tau)[j] - d["truth"][j]) * 100
            ec = np.linalg.norm(M.map_refine(Xc, tau)[j] - d["truth"][j]) * 100   # the same keypoint, clean
            res[lab].append((dist.min() * 100, e, ec))
    print(f"{ck}: {len(heat_ratio)} occluded keypoints; heat near the truth, occluded over clean: "
          f"median {np.median(heat_ratio):.2f}")
    for lab, v in res.items():
        w = np.array(v)
        ss = (w[:, 1] ** 2).sum()
        print(f"{lab}: RMSE {np.sqrt((w[:, 1] ** 2).mean()):.2f} cm")
        for lo, hi in ((0, 1), (1, 2), (2, 4), (4, 100)):
            s = w[(w[:, 0] >= lo) & (w[:, 0] < hi)]
            print(f"  nearest remaining point {lo}-{hi} cm: {len(s):3d} keypoints, RMSE {np.sqrt((s[:, 1] ** 2).mean()):.2f} "
                  f"(the same keypoints clean {np.sqrt((s[:, 2] ** 2).mean()):.2f}), "
                  f"share of the sum of squares {(s[:, 1] ** 2).sum() / ss:.2f}")
        big = w[w[:, 1] > 8]
        print(f"  errors > 8 cm: {len(big)}, share of the sum of squares {(big[:, 1] ** 2).sum() / ss:.2f}")


if __name__ == "__main__":
    main(*sys.argv[1:4])
