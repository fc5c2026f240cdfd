"""Exploration (validation scans only): the joint refinement with each keypoint's
observation weighted by its support, instead of the free peak.

    python experiments/heat_fit/support_weights.py CKPT FEATURES.pkl   # FEATURES from support_hybrid.py

q = cnt8 / ref (ref: the clean validation median per keypoint) [/ the scan's median];
"soft": weight clip(q, wmin, 1)^p; "hard": weight w below t, else 1 (ShapeModel.map_refine's
`weights`: the keypoint's error variance tau / weight), at the checkpoint's tau; beside it
the uniform refinement at other taus. Printed as support_hybrid.py's grid.
"""
import pickle
import sys

import numpy as np

from semkp.inference import load_model

OCC = "drop_keypoint 2 cameras"


def main(ck, fp):
    dec = load_model(ck).decoder
    M, tau0 = dec.model, dec.settings.shape_refine
    data = pickle.load(open(fp, "rb"))
    ref = np.median(np.stack([d["cnt8"] for d in data if d["key"] == "clean"]), 0).astype(float)

    def run(wfun, tau):
        res = {}
        for d in data:
            e = np.linalg.norm(M.map_refine(d["X"], tau, weights=wfun(d)) - d["truth"], axis=1)[d["scored"]] * 100
            res.setdefault(d["key"], []).extend(list(e ** 2))
        r = {k: np.sqrt(np.mean(v)) for k, v in res.items()}
        return (f"clean {r['clean']:.3f} occ {r[OCC]:.3f} ratio {r[OCC] / r['clean']:.3f} "
                f"rows {r['row right_lower']:.2f}/{r['row left_lower']:.2f}")

    def q_of(d, sn):
        q = d["cnt8"] / ref
        return q / np.median(q) if sn else q

    for tau in (tau0, 2e-4, 5e-4, 2e-3):
        print(f"{f'uniform tau={tau:g}':34s}", run(lambda d: None, tau), flush=True)
    for sn in (0, 1):
        for p in (1.0, 2.0, 3.0):
            for wmin in (0.01, 0.05):
                print(f"{f'soft p={p:g} wmin={wmin:g} scan={sn}':34s}",
                      run(lambda d, p=p, wmin=wmin, sn=sn: np.clip(q_of(d, sn), wmin, 1.0) ** p, tau0), flush=True)
        for t in (0.3, 0.5, 0.7):
            for w in (0.02, 0.1):
                print(f"{f'hard t={t:g} w={w:g} scan={sn}':34s}",
                      run(lambda d, t=t, w=w, sn=sn: np.where(q_of(d, sn) < t, w, 1.0), tau0), flush=True)


if __name__ == "__main__":
    main(*sys.argv[1:3])
