"""Exploration: how hard the joint refinement should pull a keypoint the missing-camera
reading reads as hit (DecoderSettings.missing_hit_weight: its observation's weight; the
smaller, the more the other five and the herd's shape place it).

    python experiments/occluded_tail/hit_weight.py CKPT CACHE.pkl [weights=1,0.3,0.1,0.03,0.01]

CACHE from cache.py. Each weight replaces the checkpoint's missing_hit_weight (the lost
keypoints' weight is left as stored); the clean inputs decode the same at every weight
(no camera is missing), so only the occluded keypoints are scored: their RMSE, and by the
size of their hole (the nearest remaining point to the truth).
"""
import pickle
import sys
from dataclasses import replace

import numpy as np
import torch

from cache import HOLE_BINS, occluded, rms
from semkp.inference import load_model
from semkp.shape.decode import decode_scan


def main(ck, cache_path, *args):
    torch.set_num_threads(1)
    opts = dict(a.split("=", 1) for a in args)
    weights = [float(w) for w in opts.get("weights", "1,0.3,0.1,0.03,0.01").split(",")]
    dec = load_model(ck).decoder
    M, s0 = dec.model, dec.settings
    occ = list(occluded(pickle.load(open(cache_path, "rb"))))
    holes = np.array([np.linalg.norm(p.numpy() - truth[j], axis=1).min() * 100 for _, j, truth, _, p, _ in occ])
    print(f"{ck}: {len(occ)} occluded keypoints; stored missing_hit_weight {s0.missing_hit_weight:g}, "
          f"tau {s0.shape_refine:g}")
    print("| hit weight | RMSE | " + " | ".join(f"hole {lo}-{hi} cm ({int(((holes >= lo) & (holes < hi)).sum())})" for lo, hi in HOLE_BINS) + " |")
    print("|---|---|" + "---|" * len(HOLE_BINS))
    for w in weights:
        s = replace(s0, missing_hit_weight=w)
        e = []
        for name, j, truth, h, p, cam in occ:
            d = decode_scan(h, p, M, s, cam)
            e.append(np.linalg.norm(d.keypoints[j] - truth[j]) * 100)
        e = np.array(e)
        print(f"| {w:g} | {rms(e):.3f} | " + " | ".join(f"{rms(e[(holes >= lo) & (holes < hi)]):.2f}" for lo, hi in HOLE_BINS) + " |")


if __name__ == "__main__":
    main(*sys.argv[1:])
