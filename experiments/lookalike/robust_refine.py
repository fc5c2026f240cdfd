"""Exploration: a joint refinement that lets a keypoint the others disagree with go, on the
clean and stretched heats (not pre-registered; for choosing what to pre-register).

    python experiments/lookalike/robust_refine.py CKPT VAL.pkl OOD.pkl [scales=inf,0.1,0.07,0.05,0.03]

The decoder's joint refinement (ShapeModel.map_refine) moves the fitted keypoints O
towards the herd's shape, each with variance tau: a wrong keypoint pulls the right ones.
Here each keypoint's observation weight is first scaled by 1 / (1 + (r_j / c)^2) (a Cauchy
weight), r_j the distance from O_j to where the refinement puts keypoint j from the
others alone (the same refinement with its weight near 0): a keypoint far from where the
others put it is left more to them. c = inf is the shipped decoder. Printed: the RMSE
(cm) on the validation scans (VAL.pkl, heats.py root=... split=val), on the 24 OOD
collections clean and with the amended look-alikes (OOD.pkl, stress.py snap=1).
"""
from __future__ import annotations

import pickle
import sys

import numpy as np
import torch

from semkp.inference import load_model
from semkp.shape.fit import rmse_cm as rmse
from semkp.transfer.collections import REFERENCE
from stress import stretched

LOO = 1e-6   # the weight that leaves a keypoint to the others


def robust(model, c: float):
    """model.map_refine with each keypoint's weight scaled by its Cauchy weight at scale c."""
    plain = model.map_refine

    def refine(O, tau, iterations=None, weights=None):
        kw = {} if iterations is None else {"iterations": iterations}
        if not np.isfinite(c) or not tau > 0:
            return plain(O, tau, weights=weights, **kw)
        O = np.asarray(O, np.float64)
        m = O.shape[-2]
        w = np.ones(O.shape[:-1]) if weights is None else np.broadcast_to(np.asarray(weights, np.float64), O.shape[:-1])
        # m refinements at once, the j-th with keypoint j's weight near 0
        Wl = np.repeat(w[..., None, :], m, axis=-2).copy()
        idx = np.arange(m)
        Wl[..., idx, idx] = LOO
        Xl = plain(np.repeat(O[..., None, :, :], m, axis=-3), tau, weights=Wl, **kw)   # (..., m, m, 3)
        r = np.linalg.norm(Xl[..., idx, idx, :] - O, axis=-1)                          # (..., m)
        return plain(O, tau, weights=w / (1.0 + (r / c) ** 2), **kw)
    return refine


def decode_all(dec, scans, stretch: bool):
    out = []
    for _, pts, heat, cam, truth in scans:
        h = stretched(pts, heat, 0.12, 1.1, snap=True)[0] if stretch else heat
        X = dec.decode(torch.from_numpy(h)[None], torch.from_numpy(pts)[None],
                       camera=None if cam is None else cam[None])[0].keypoints
        out.append((X, truth))
    return out


def main(argv) -> int:
    ckpt, val_path, ood_path = argv[:3]
    args = dict(a.split("=", 1) for a in argv[3:])
    scales = [float(c) for c in args.get("scales", "inf,0.1,0.07,0.05,0.03").split(",")]
    p = load_model(ckpt)
    dec = p.decoder
    val = pickle.loads(open(val_path, "rb").read())["collections"]["val"]
    ood = pickle.loads(open(ood_path, "rb").read())["collections"]
    ood = [s for name, scans in ood.items() if name != REFERENCE for s in scans]
    plain = dec.model.map_refine
    print(f"{args.get('label', ckpt)}: tau {dec.settings.shape_refine:g} m^2; {len(val)} validation scans, "
          f"{len(ood)} OOD scans")
    print("| c (m) | validation | OOD clean | OOD stretched | OOD stretched, leg tops |")
    print("|---|---|---|---|---|")
    legs = [0, 1, 4, 5]
    for c in scales:
        dec.model.map_refine = robust(dec.model, c)
        try:
            v = decode_all(dec, val, False)
            oc = decode_all(dec, ood, False)
            os_ = decode_all(dec, ood, True)
        finally:
            dec.model.map_refine = plain
        R = lambda rows, k=slice(None): rmse(np.stack([x[k] for x, _ in rows]), np.stack([t[k] for _, t in rows]))
        print(f"| {c:g} | {R(v):.3f} | {R(oc):.3f} | {R(os_):.3f} | {R(os_, legs):.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
