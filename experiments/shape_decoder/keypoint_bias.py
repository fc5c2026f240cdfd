"""Exploration (a report, no decision): each keypoint's mean signed error, in the rig's
frame (x across the race, y along it, +y towards the rump; z up), at each stage of the
decoder: the searched modes (refined like `refined`), after the heat fit, and after the
joint refinement (the decoder's answer).

    python experiments/shape_decoder/keypoint_bias.py CKPT [val|test] [...more CKPTs]

val: the default data set's validation split (27 scans); test: its test collection (136
scans, another rig build and herd). Mirror-averaged heat, the input rows of evaluate,
the checkpoint's own decoder with its camera ids.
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
from semkp.shape.decode import find_candidates, fit_searched, search

CONF = Path(__file__).resolve().parents[2] / "conf"
NAMES = ("right_rear", "right_front", "hip", "neck", "left_front", "left_rear")


def files_of(pred, split: str) -> list:
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("robustness", overrides=["progress=false"])
    if split == "val":
        return datamodule_for_checkpoint(cfg.data, pred.meta).files["val"]
    from semkp.synthetic import ensure_synthetic
    from semkp.synthetic.config import load_preset
    return find_scans(ensure_synthetic(load_preset("default"), n_jobs=1) / "test" / io.PREPROCESSED)


def stages(pred, path) -> tuple:
    """(searched, fitted, final) keypoints (m, 3) metres and the truth of one scan."""
    scan = io.read_npz(path)
    rows = input_rows(scan.n, scan.name, pred.n_points, pred.min_points, 0, path)
    pts = torch.from_numpy(np.ascontiguousarray(scan.points[rows], np.float32))
    s, model = pred.decoder.settings, pred.decoder.model
    heat = pred.heat(pts[None])[0].float()
    d = search(find_candidates(heat, pts, s), model, replace(s, shape_refine=0.0))
    fitted = (fit_searched(heat, pts, d.keypoints, d.placed, s.heat_fit, s.heat_fit_peak, s.support_ref,
                           s.hole_support, s.heat_fit_share) if s.heat_fit > 0 else d.keypoints)
    final = pred.decoder.decode(heat[None], pts[None], None, np.asarray(scan.camera)[rows][None])[0].keypoints
    return d.keypoints, fitted, final, scan.keypoints.astype(np.float64)


def main() -> None:
    args = sys.argv[1:]
    split = next((a for a in args if a in ("val", "test")), "val")
    torch.set_num_threads(1)
    for ckpt in [a for a in args if a not in ("val", "test")] or ["pretrained"]:
        pred = load_model(ckpt)
        rows = [stages(pred, f) for f in files_of(pred, split)]
        truth = np.stack([r[3] for r in rows])
        print(f"\n## {Path(ckpt).name}, {split} ({len(rows)} scans): mean error x / y / z (cm), RMSE\n")
        print("| stage | " + " | ".join(NAMES) + " |\n|" + "---|" * (len(NAMES) + 1))
        for k, stage in enumerate(("searched", "heat fit", "final")):
            e = (np.stack([r[k] for r in rows]) - truth) * 100
            cells = [f"{e[:, j, 0].mean():+.2f} / {e[:, j, 1].mean():+.2f} / {e[:, j, 2].mean():+.2f}, "
                     f"{np.sqrt((e[:, j] ** 2).sum(1).mean()):.2f}" for j in range(len(NAMES))]
            print(f"| {stage} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
