"""The thirty-fourth (preregistered_2026-12-24.md): per scan, the decoder's energy, the
energy gap to its runner-up configuration, the refinement shift and the lowest peak heat,
with the scan's RMSE; on the validation split and on the union of the out-of-distribution
collections (stride_long and compound_all at 96 scans, the others at 24).

    python experiments/plausibility/features.py CKPT LABEL [missing_cameras=true]

Writes experiments/plausibility/raw/LABEL.npz: for each set (val, ood) the arrays rmse
(S,) cm, energy, gap, shift (cm), peak (the lowest peak heat), collection names.
"""
from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir

from semkp import io
from semkp.data import datamodule_for_checkpoint, find_scans
from semkp.inference import input_rows, load_model
from semkp.shape.decode import _one_placed_mask, _score, decode_scan, find_candidates, search
from semkp.transfer.collections import FACTORS, REFERENCE
from semkp.transfer.run import ensure_collections

HERE = Path(__file__).resolve().parent
CONF = HERE.parent.parent / "conf"
AT_96 = ("stride_long", "compound_all")


def runner_up(cands, model, s) -> float:
    """The second-lowest energy over every configuration the search could choose (at
    most one keypoint placed), by enumeration."""
    sizes = [len(u) + 1 for u in cands.unary]
    miss = -np.log(float(s.missing_heat))
    grid = np.zeros(sizes)
    for j, u in enumerate(cands.unary):
        grid = grid + np.append(u, miss).reshape([-1 if i == j else 1 for i in range(len(sizes))])
    flat = grid.reshape(-1)
    todo = np.flatnonzero(_one_placed_mask(sizes))
    e = np.concatenate([_score(np.stack(np.unravel_index(c, sizes), 1), flat[c], cands, model, s, sizes)[0]
                        for c in np.array_split(todo, max(1, len(todo) // 4096))])
    return float(np.partition(e, 1)[1]) if len(e) > 1 else float("inf")


def features(pred, pts, truth, camera) -> tuple:
    dec = pred.decoder
    heat = pred.heat(pts[None])[0].float()
    s = dec.settings
    cands = find_candidates(heat, pts, s)
    searched = search(cands, dec.model, replace(s, shape_refine=0.0))
    d = decode_scan(heat, pts, dec.model, s, camera)
    rmse = float(np.sqrt(np.mean(np.sum((d.keypoints - truth) ** 2, 1)))) * 100
    shift = float(np.sqrt(np.mean(np.sum((d.keypoints - searched.keypoints) ** 2, 1)))) * 100
    gap = runner_up(cands, dec.model, s) - d.energy
    return rmse, d.energy, gap, shift, float(cands.peak.min())


def score_files(pred, files, seed: int = 0) -> dict:
    out = {k: [] for k in ("rmse", "energy", "gap", "shift", "peak")}
    for path in files:
        scan = io.read_npz(path)
        rows = input_rows(scan.n, scan.name, pred.n_points, pred.min_points, seed, path)
        pts = torch.from_numpy(np.ascontiguousarray(scan.points[rows], np.float32))
        cam = None if scan.camera is None else np.asarray(scan.camera)[rows]
        for k, v in zip(out, features(pred, pts, scan.keypoints.astype(np.float64), cam)):
            out[k].append(v)
    return {k: np.array(v) for k, v in out.items()}


def main() -> None:
    ckpt, label = sys.argv[1], sys.argv[2]
    torch.set_num_threads(1)
    pred = load_model(ckpt)
    if any(a == "missing_cameras=true" for a in sys.argv[3:]):
        pred.set_missing_cameras(True)
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("robustness", overrides=["progress=false"])
    res = {}
    val = score_files(pred, datamodule_for_checkpoint(cfg.data, pred.meta).files["val"])
    res.update({f"val_{k}": v for k, v in val.items()})
    ood = [f for f in FACTORS if f.name != REFERENCE]
    folders = ensure_collections([f for f in ood if f.name not in AT_96], "default", 24)
    folders.update(ensure_collections([f for f in ood if f.name in AT_96], "default", 96))
    parts, names = [], []
    for f in ood:
        r = score_files(pred, find_scans(folders[f.name]))
        parts.append(r)
        names += [f.name] * len(r["rmse"])
        print(f"{label} {f.name}: {len(r['rmse'])} scans, RMSE {np.sqrt(np.mean(r['rmse'] ** 2)):.2f} cm", flush=True)
    res.update({f"ood_{k}": np.concatenate([p[k] for p in parts]) for k in parts[0]})
    res["ood_collection"] = np.array(names)
    (HERE / "raw").mkdir(exist_ok=True)
    np.savez(HERE / "raw" / f"{label}.npz", **res)
    print(f"{label}: val {len(val['rmse'])} scans, OOD {len(names)} scans")


if __name__ == "__main__":
    main()
