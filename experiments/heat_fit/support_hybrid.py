"""Exploration (validation scans only): the free peak only where a keypoint lost its support.

    python experiments/heat_fit/support_hybrid.py CKPT CACHE.pkl FEATURES.pkl   # CACHE from cache_validation.py
    python experiments/heat_fit/support_hybrid.py CKPT CACHE.pkl FEATURES.pkl grid

First (FEATURES.pkl missing): per input of the cache, the stored decoder's searched
keypoints O, the adopted fit X (local peak, the checkpoint's radius), the free-peak fits
at 0.15 / 0.2 / 0.25 m, and per keypoint the support features: points within 3 / 5 / 8 cm
of X, the nearest point's distance, the hottest heat within 5 cm and the peak heat.
Printed: each feature's median, clean against occluded (the keypoint whose two main
cameras were dropped), and its AUROC for telling them apart, raw and normalised by the
keypoint's clean median.
Then (`grid`): the free peak used where q = (cnt8 / ref) [/ the scan's median] < t, ref
the clean validation median per keypoint, jointly refined at the checkpoint's tau:
validation RMSE (cm) of the clean scans, the occluded keypoint and the lost rows.
The fifteenth pre-registered test took q over the scan's median, t = 0.5, the
checkpoint's radius (experiments/shape_decoder/preregistered_2026-12-22.md).
"""
import pickle
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from semkp.inference import load_model
from semkp.shape.decode import find_candidates, fit_searched, search

torch.set_num_threads(1)
FEATURES = ("cnt3", "cnt5", "cnt8", "nn", "hmax5", "peak")
OCC = "drop_keypoint 2 cameras"


def features(dec, rows):
    s = dec.settings
    s0 = replace(s, shape_refine=0.0)
    data = []
    for key, scored, truth, heat, pts in rows:
        h = heat.float()
        c = find_candidates(h, pts, s0)
        d = search(c, dec.model, s0)
        X = fit_searched(h, pts, d.keypoints, d.placed, s.heat_fit)
        P, H = pts.double().numpy(), h.double().numpy()
        D = np.sqrt(((P[None] - X[:, None]) ** 2).sum(-1))                  # (m, n)
        f = {f"cnt{int(r * 100)}": (D <= r).sum(1) for r in (0.03, 0.05, 0.08)}
        f["nn"] = D.min(1)
        f["hmax5"] = np.array([H[D[j] <= 0.05, j].max() if (D[j] <= 0.05).any() else 0 for j in range(len(X))])
        f["peak"] = c.peak
        for r in (0.15, 0.2, 0.25):
            f[f"Xfree{r}"] = fit_searched(h, pts, d.keypoints, d.placed, r, "free")
        data.append(dict(key=key, scored=scored, truth=truth, O=d.keypoints, X=X, placed=d.placed, **f))
    return data


def auroc(pos, neg):
    v = np.concatenate([pos, neg])
    r = v.argsort().argsort() + 1
    return (r[:len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg))


def separation(data):
    def grab(kind):
        return np.array([[j, np.linalg.norm(d["X"][j] - d["truth"][j]) * 100] + [d[f][j] for f in FEATURES]
                         for d in data if d["key"] == kind for j in np.flatnonzero(d["scored"])])
    C, O = grab("clean"), grab(OCC)
    for j in range(6):
        c, o = C[C[:, 0] == j], O[O[:, 0] == j]
        print(f"kp{j} err clean {np.sqrt((c[:, 1] ** 2).mean()):.2f} occ {np.sqrt((o[:, 1] ** 2).mean()):.2f}  "
              + "  ".join(f"{n}: {np.median(c[:, 2 + i]):.3g}/{np.median(o[:, 2 + i]):.3g}" for i, n in enumerate(FEATURES)))
    for i, n in enumerate(FEATURES):
        med = np.array([np.median(C[C[:, 0] == j, 2 + i]) for j in range(6)])
        cn, on = C[:, 2 + i] / med[C[:, 0].astype(int)], O[:, 2 + i] / med[O[:, 0].astype(int)]
        print(f"{n}: AUROC of 'occluded lower', raw {1 - auroc(O[:, 2 + i], C[:, 2 + i]):.3f}, "
              f"per keypoint normalised {1 - auroc(on, cn):.3f}")


def grid(dec, data):
    M, tau = dec.model, dec.settings.shape_refine
    ref = np.median(np.stack([d["cnt8"] for d in data if d["key"] == "clean"]), 0).astype(float)

    def run(pick):
        res, switched = {}, {}
        for d in data:
            X0, sw = pick(d)
            e = np.linalg.norm(M.map_refine(X0, tau) - d["truth"], axis=1)[d["scored"]] * 100
            res.setdefault(d["key"], []).extend(list(e ** 2))
            switched.setdefault(d["key"], []).extend(list(sw[d["scored"]]))
        r = {k: np.sqrt(np.mean(v)) for k, v in res.items()}
        return (f"clean {r['clean']:.3f} occ {r[OCC]:.3f} ratio {r[OCC] / r['clean']:.3f} rows "
                f"{r['row right_lower']:.2f}/{r['row left_lower']:.2f}  switched clean "
                f"{np.mean(switched['clean']):.3f} occ {np.mean(switched[OCC]):.3f}")

    print(f"{'local (adopted)':34s}", run(lambda d: (d["X"], np.zeros(6, bool))), flush=True)
    for R in (0.15, 0.2, 0.25):
        print(f"{f'free {R}':34s}", run(lambda d: (d[f"Xfree{R}"], np.ones(6, bool))), flush=True)
        for sn in (0, 1):
            for t in (0.3, 0.4, 0.5, 0.6, 0.7):
                def pick(d, t=t, sn=sn, R=R):
                    q = d["cnt8"] / ref
                    sw = (q / np.median(q) if sn else q) < t
                    return np.where(sw[:, None], d[f"Xfree{R}"], d["X"]), sw
                print(f"{f'hybrid free{R} q<{t} scan={sn}':34s}", run(pick), flush=True)


def main(ck, cache, out, mode=None):
    dec = load_model(ck).decoder
    out = Path(out)
    if not out.is_file():
        data = features(dec, pickle.load(open(cache, "rb")))
        pickle.dump(data, open(out, "wb"))
    data = pickle.load(open(out, "rb"))
    if mode == "grid":
        grid(dec, data)
    else:
        separation(data)


if __name__ == "__main__":
    main(*sys.argv[1:5])
