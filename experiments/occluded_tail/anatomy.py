"""Exploration: what goes wrong where an occluded keypoint ends far off.

    python experiments/occluded_tail/anatomy.py CKPT CACHE.pkl [limit_cm=8]

CACHE from cache.py. Each occluded keypoint decoded with the checkpoint's decoder (its
missing-camera reading on), then per keypoint: its final error and the searched mode's
(before the heat fit and the joint refinement), whether the search placed it, the
missing cameras' share of its points (the reading's loss), the rank of the chosen mode
among its candidates and the nearest candidate to the truth, the error of placing it from
the other five decoded keypoints (ShapeModel.place_missing), the heat of the chosen mode
and the truth's rank in its heat. Printed: the RMSE, the share of the sum of squares
beyond `limit_cm`, and one line per keypoint beyond it.
"""
from __future__ import annotations

import pickle
import sys
from dataclasses import replace

import numpy as np
import torch

from cache import HOLE_BINS, occluded, rms
from semkp.inference import load_model
from semkp.shape.decode import decode_scan, find_candidates, search


def rows_of(dec, cache):
    M, s = dec.model, dec.settings
    out = []
    for name, j, truth, h, p, cam in occluded(cache):
        pts, heat = p.numpy(), h.numpy()
        d = decode_scan(h, p, M, s, cam)
        cands = find_candidates(h, p, s)
        ds = search(cands, M, replace(s, shape_refine=0.0))
        _, loss = s.read_cameras(cam)
        e = np.linalg.norm(d.keypoints[j] - truth[j]) * 100
        es = np.linalg.norm(ds.keypoints[j] - truth[j]) * 100
        cd = np.linalg.norm(cands.positions[j] - truth[j], axis=1) * 100
        chosen = -1 if ds.placed[j] else int(np.flatnonzero(cands.index[j] == ds.index[j])[0])
        pm = np.linalg.norm(M.place_missing(d.keypoints[None], j)[0] - truth[j]) * 100
        pt = np.linalg.norm(M.place_missing(truth[None], j)[0] - truth[j]) * 100
        dist = np.linalg.norm(pts - truth[j], axis=1)
        hole = float(dist.min() * 100)
        rank = int((heat[:, j] > heat[np.argmin(dist), j]).sum())
        out.append(dict(scan=name, j=j, err=e, searched=es, placed=bool(ds.placed[j]),
                        loss=float(loss[j]) if loss is not None else 0.0, chosen=chosen,
                        nearest=int(np.argmin(cd)), nearest_cm=float(cd.min()), place_cm=pm, place_true_cm=pt, hole_cm=hole,
                        heat=float(np.exp(-cands.unary[j][chosen])) if chosen >= 0 else float("nan"),
                        peak=float(cands.peak[j]), truth_rank=rank, n_cands=len(cd)))
    return out


def main(ckpt, cache_path, limit="8"):
    torch.set_num_threads(1)
    dec = load_model(ckpt).decoder
    rows = rows_of(dec, pickle.load(open(cache_path, "rb")))
    lim = float(limit)
    e = np.array([r["err"] for r in rows])
    big = [r for r in rows if r["err"] > lim]
    print(f"{ckpt}: {len(rows)} occluded keypoints, RMSE {rms(e):.3f} cm; "
          f"{len(big)} beyond {lim:g} cm hold {(e[e > lim] ** 2).sum() / (e ** 2).sum():.2f} of the sum of squares; "
          f"without them {np.sqrt((e[e <= lim] ** 2).sum() / len(e)):.3f}")
    print("scan                 kp  err  searched placed loss chosen nearest(cm) place_cm heat/peak truth_rank")
    for r in sorted(big, key=lambda r: -r["err"]):
        print(f"{r['scan']:20s} {r['j']}  {r['err']:5.1f}  {r['searched']:5.1f}  {int(r['placed'])}  {r['loss']:.2f}  "
              f"{r['chosen']:2d}/{r['n_cands']}  {r['nearest']} ({r['nearest_cm']:.1f})  {r['place_cm']:5.1f}  "
              f"{r['heat']:.2f}/{r['peak']:.2f}  {r['truth_rank']}")
    print("| nearest remaining point to the truth | keypoints | decoder RMSE | placed from the true other five | the better of the two (oracle) | share of the decoder's sum of squares |")
    print("|---|---|---|---|---|---|")
    for lo, hi in HOLE_BINS:
        b = [r for r in rows if lo <= r["hole_cm"] < hi]
        de, pt = np.array([r["err"] for r in b]), np.array([r["place_true_cm"] for r in b])
        print(f"| {lo}-{hi} cm | {len(b)} | {rms(de):.2f} | {rms(pt):.2f} | {rms(np.minimum(de, pt)):.2f} | "
              f"{(de ** 2).sum() / (e ** 2).sum():.2f} |")
    by = {}
    for r in rows:
        by.setdefault(r["j"], []).append(r["err"])
    print("per keypoint RMSE:", {j: round(rms(v), 2) for j, v in sorted(by.items())})
    return rows


if __name__ == "__main__":
    main(*sys.argv[1:])
