"""Can the decoder undo the real scan's failure? A synthetic check on a model's own heat.

    python experiments/shape_decoder/stretched_legs.py CACHE.pkl [shift=0.12] [hotter=1.1]
        [weights=0.1,0.3,1] [collections=in_distribution,randomized] [refine=0] [ckpt=PATH]

On the bundled model a real annotated scan had its front leg tops 10-13 cm too far forward
and its rear ones 7-15 cm too far back (a leg base 1.09 m long where the animal's is
0.88 m), while the true places were still hot. This puts that failure into scans whose
heat was fine: each leg top gets one more heat mode `shift` metres along the race from its
first mode (front legs towards -y, ahead; rear legs towards +y, behind), `hotter` times
the first mode's heat, so refined takes all four look-alikes (the leg base `2 * shift`
longer). Then it decodes with each weight (the checkpoint's placement heat) and prints the
RMSE and the share of scans where every leg top is back within 5 cm of its first mode.
CACHE.pkl: the candidates that headroom.py's `cache=` wrote for a checkpoint. `refine=T`:
every decoding (clean and stretched) with the joint refinement at variance T (m^2,
DecoderSettings.shape_refine). `ckpt=PATH`: decode with that checkpoint's stored shape
decoder (model and settings) instead of the cache's, e.g. a refit of the same network.
"""
from __future__ import annotations

import pickle
import sys
from dataclasses import replace

import numpy as np

from semkp.shape.decode import Candidates, search
from stretch_discrimination import FORE as FRONT, HIND as REAR


def with_lookalikes(c: Candidates, shift: float, hotter: float) -> Candidates:
    pos, idx, un = list(c.positions), list(c.index), list(c.unary)
    for j in FRONT + REAR:
        decoy = pos[j][0] + np.array([0.0, -shift if j in FRONT else shift, 0.0])
        pos[j] = np.vstack([decoy, pos[j]])
        idx[j] = np.concatenate([[idx[j][0]], idx[j]])
        un[j] = np.concatenate([[un[j][0] - np.log(hotter)], un[j]])
    return Candidates(pos, idx, un, c.peak)


def main(argv) -> int:
    args = dict(a.split("=", 1) for a in argv[1:])
    d = pickle.loads(open(argv[0], "rb").read())
    model, S = d["model"], d["settings"]
    if "ckpt" in args:
        from semkp.inference import load_model
        dec = load_model(args["ckpt"]).decoder
        model, S = dec.model, dec.settings
    S = replace(S, shape_refine=float(args.get("refine", getattr(S, "shape_refine", 0.0))))
    shift, hotter = float(args.get("shift", 0.12)), float(args.get("hotter", 1.1))
    weights = [float(w) for w in args.get("weights", "0.1,0.3,1").split(",")]
    names = args.get("collections", "in_distribution,randomized").split(",")
    print(f"look-alikes {shift * 100:.0f} cm along the race, {hotter:g} x the heat; "
          f"checkpoint weight {S.weight:g}, placement heat {S.missing_heat:g}, joint refinement "
          f"{S.shape_refine:g} m^2")
    print("| collection | clean refined | clean decoder | stretched refined | "
          + " | ".join(f"stretched w={w:g} (legs back)" for w in weights) + " |")
    print("|---|---|---|---|" + "---|" * len(weights))
    r = lambda X, T: np.sqrt(np.mean(np.sum((X - T) ** 2, -1))) * 100
    for name in names:
        scans = d["scans"][name]
        T = np.stack([t for _, t in scans])
        first = np.stack([np.stack([p[0] for p in c.positions]) for c, _ in scans])
        clean = np.stack([search(c, model, S).keypoints for c, _ in scans])
        bad = [with_lookalikes(c, shift, hotter) for c, _ in scans]
        ref_bad = np.stack([np.stack([p[0] for p in c.positions]) for c in bad])
        cells = []
        for w in weights:
            X = np.stack([search(c, model, replace(S, weight=w)).keypoints for c in bad])
            legs = FRONT + REAR
            back = np.all(np.linalg.norm(X[:, legs] - first[:, legs], axis=-1) < 0.05, axis=1)
            cells.append(f"{r(X, T):.2f} ({100 * back.mean():.0f} %)")
        print(f"| {name} | {r(first, T):.2f} | {r(clean, T):.2f} | {r(ref_bad, T):.2f} | "
              + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
