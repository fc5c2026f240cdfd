"""Where the decoder's recovery from the look-alikes happens: each leg top's move outward
from its true peak (towards the look-alike) after each stage, on the stretched heats.

    python experiments/lookalike/stages.py CKPT CACHE.pkl [collections=all] [shift=0.12] [snap=0]

Stages: refined (the look-alike's side, as the real scan failed); the search (the
checkpoint's weight, no refinement); the heat fit of the searched keypoints (the stored
radius and peak); the whole decoder (the joint refinement and the camera reading too).
Per stage: the mean move outward along the race (cm; the look-alike sits `shift` out), the
share of leg tops more than half of `shift` out, and the leg tops' RMSE against the truth.
"""
from __future__ import annotations

import pickle
import sys
from dataclasses import replace

import numpy as np
import torch

from semkp.inference import load_model
from semkp.inference.keypoints import extract_keypoints
from semkp.shape.decode import find_candidates, fit_searched, search
from semkp.transfer.collections import REFERENCE
from stress import FORE, REAR, stretched

LEGS = list(FORE + REAR)
OUTWARD = np.array([-1.0 if j in FORE else 1.0 for j in LEGS])   # along y


def main(argv) -> int:
    ckpt, cache_path = argv[0], argv[1]
    args = dict(a.split("=", 1) for a in argv[2:])
    shift = float(args.get("shift", 0.12))
    p = load_model(ckpt)
    dec, S = p.decoder, p.decoder.settings
    cache = pickle.loads(open(cache_path, "rb").read())
    names = [n for n in cache["collections"] if n != REFERENCE] if args.get("collections", "all") == "all" \
        else args["collections"].split(",")
    res = {k: [] for k in ("refined", "search", "heat fit", "decoder")}
    for name in names:
        for _, pts, heat, cam, truth in cache["collections"][name]:
            h, p0, _ = stretched(pts, heat, shift, 1.1, snap=args.get("snap", "0") in ("1", "true"))
            H, P = torch.from_numpy(h), torch.from_numpy(pts)
            d = search(find_candidates(H, P, S), dec.model, replace(S, shape_refine=0.0))
            stages = {"refined": extract_keypoints(H[None], P[None], "refined", 0.03)[0].double().numpy(),
                      "search": d.keypoints,
                      "heat fit": fit_searched(H, P, d.keypoints, d.placed, S.heat_fit, S.heat_fit_peak)
                      if S.heat_fit > 0 else d.keypoints,
                      "decoder": dec.decode(H[None], P[None], camera=None if cam is None else cam[None])[0].keypoints}
            for k, X in stages.items():
                res[k].append(np.stack([(X[LEGS, 1] - p0[LEGS, 1]) * OUTWARD,
                                        np.linalg.norm(X[LEGS] - truth[LEGS], axis=1)], 1))
    print(f"{args.get('label', ckpt)}: {sum(len(cache['collections'][n]) for n in names)} stretched scans "
          f"of {len(names)} collections, look-alikes {shift * 100:g} cm out")
    print("| stage | mean move outward (cm) | leg tops > half way out | leg-top RMSE (cm) |")
    print("|---|---|---|---|")
    for k, v in res.items():
        v = np.stack(v)
        print(f"| {k} | {100 * v[..., 0].mean():.2f} | {100 * (v[..., 0] > shift / 2).mean():.0f} % | "
              f"{100 * np.sqrt((v[..., 1] ** 2).mean()):.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
