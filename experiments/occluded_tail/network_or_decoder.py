"""Exploration: how much of the occluded keypoint's error is the network's, how much the decoder's.

    python experiments/occluded_tail/network_or_decoder.py CKPT CACHE.pkl > OUT.md

CACHE from cache.py (a split's scans, clean and with each keypoint's two main cameras
dropped). drop_keypoint only removes points, so every point of an occluded input is a
point of its clean input, where the network saw the whole scan. Each occluded keypoint is
decoded four ways: with the heat the network gives the occluded input (as shipped) or
with the heat it gave those same points in the clean input (what a network whose heat
did not change when cameras go missing would give), each with the decoder's
missing-camera reading on (as shipped) and off. Beside them, the same keypoint decoded
on the clean scan. Rows: the size of the hole (the nearest remaining point to the truth).
"""
import pickle
import sys

import numpy as np
import torch
from scipy.spatial import cKDTree

from cache import HOLE_BINS, rms
from semkp.inference import load_model
from semkp.shape.decode import decode_scan

BINS = (*HOLE_BINS, (0, 100))   # the last: all
COLUMNS = ("its own heat, reading on (as shipped)", "the clean input's heat on the same points, reading on",
           "its own heat, reading off", "the clean input's heat on the same points, reading off",
           "the same keypoint on the clean scan (as shipped)")


def errors(dec, rows):
    """-> (N, 7): keypoint j, hole cm, then the five columns' errors cm, one row per occluded input."""
    M, s = dec.model, dec.settings
    clean = {r[0]: r for r in rows if r[1] == "clean"}
    trees = {name: cKDTree(r[4]) for name, r in clean.items()}   # one per scan, for its m inputs
    on_clean = {}
    for name, (_, _, _, truth, pts, heat, cam) in clean.items():
        d = decode_scan(torch.from_numpy(heat.astype(np.float32)), torch.from_numpy(pts), M, s, cam.astype(np.int64))
        on_clean[name] = np.linalg.norm(d.keypoints - truth, axis=1) * 100
    out = []
    for name, key, aff, truth, pts, heat, cam in rows:
        if key != "occluded":
            continue
        j = int(np.flatnonzero(aff)[0])
        c = clean[name]
        gap, idx = trees[name].query(pts)
        if gap.max() > 1e-6:
            raise SystemExit(f"{name}: an occluded input's point is not in its clean input ({gap.max():.2e} m)")
        own, seen = torch.from_numpy(heat.astype(np.float32)), torch.from_numpy(c[5][idx].astype(np.float32))
        p, camera = torch.from_numpy(pts), cam.astype(np.int64)
        e = [np.linalg.norm(decode_scan(h, p, M, s, ca).keypoints[j] - truth[j]) * 100
             for ca in (camera, None) for h in (own, seen)]
        hole = float(np.linalg.norm(pts - truth[j], axis=1).min() * 100)
        out.append((j, hole, *e, on_clean[name][j]))
    return np.array(out)


def main(ckpt, cache_path):
    torch.set_num_threads(1)
    a = errors(load_model(ckpt).decoder, pickle.load(open(cache_path, "rb")))
    print(f"{ckpt}, {cache_path}: {len(a)} occluded keypoints, RMSE (cm) by the size of the hole\n")
    print("| nearest remaining point to the truth | keypoints | " + " | ".join(COLUMNS) + " |")
    print("|---" * (len(COLUMNS) + 2) + "|")
    for lo, hi in BINS:
        k = (a[:, 1] >= lo) & (a[:, 1] < hi)
        label = "all" if (lo, hi) == (0, 100) else f"{lo}-{hi} cm" if hi < 100 else f"{lo} cm and more"
        print(f"| {label} | {k.sum()} | " + " | ".join(f"{rms(a[k, c]):.2f}" for c in (2, 3, 4, 5, 6)) + " |")


if __name__ == "__main__":
    main(*sys.argv[1:3])
