"""Would the validation split choose a placement heat that helps an occluded keypoint?

The decoder places a keypoint from the others (the shape model's conditional mean) when
its heat is charged as `missing_heat` and that beats every heat mode. Training chooses
missing_heat on the validation scans, which are complete: all four candidate values
score the same there (the bundled model's fit report), so the choice falls to the
largest by rule and says nothing about occlusion. This script asks what the validation
split would choose if each of its scans were also scored with each keypoint's two main
cameras dropped (robustness's drop_keypoint fault, simulated on validation scans, never
test ones): per missing_heat, the clean RMSE and the occluded keypoints' RMSE.

    python experiments/shape_decoder/occlusion_placement.py CKPT [OUT.json]

The network runs once per input (its heat is mirror-averaged as predict's is); each
missing_heat then only re-runs the search. Writes OUT.json (default
occlusion_placement_LABEL.json beside this file, LABEL from CKPT's folder name).
"""
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir

from semkp import io
from semkp.cli import CONF_DIR
from semkp.data import datamodule_for_checkpoint
from semkp.inference import load_model
from semkp.inference.predictor import input_rows
from semkp.robustness.camera_faults import drop_cameras, keypoint_cameras
from semkp.shape.decode import find_candidates, search

#: Placement heats scored: training's four and six more willing ones (1: placing is free).
MISSING_HEATS = (1e-4, 1e-3, 1e-2, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0)
#: Cameras dropped per keypoint (robustness's "2 cameras" severity).
K_CAMERAS = 2


def main(ckpt: str, out: str | None = None) -> dict:
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("robustness", overrides=["progress=false"])
    pred = load_model(ckpt)
    assert pred.decoder is not None, "the checkpoint has no shape decoder"
    dm = datamodule_for_checkpoint(cfg.data, pred.meta)
    files = dm.files["val"]
    model, base = pred.decoder.model, pred.decoder.settings
    clean_err = {mh: [] for mh in MISSING_HEATS}      # (m,) cm per scan
    occl_err = {mh: [] for mh in MISSING_HEATS}       # cm of the occluded keypoint
    placed = {mh: 0 for mh in MISSING_HEATS}
    for path in files:                                # loop over the validation scans
        scan = io.read_npz(path)
        truth = scan.keypoints.astype(np.float64)
        inputs = [(None, scan)]
        for j in range(scan.m):                       # each keypoint occluded in turn
            ids = keypoint_cameras(scan, j, K_CAMERAS)
            if ids:
                inputs.append((j, drop_cameras(scan, ids)))
        for j, x in inputs:
            rows = input_rows(x.n, scan.name, pred.n_points, pred.min_points, 0)
            pts = torch.from_numpy(np.ascontiguousarray(x.points[rows], np.float32))[None]
            heat = pred.heat(pts)[0].float()
            cands = find_candidates(heat, pts[0], base)
            for mh in MISSING_HEATS:
                d = search(cands, model, replace(base, missing_heat=mh))
                err = np.linalg.norm(d.keypoints.astype(np.float64) - truth, axis=1) * 100.0
                if j is None:
                    clean_err[mh].append(err)
                else:
                    occl_err[mh].append(err[j])
                    placed[mh] += int(d.placed[j])
    rms = lambda a: float(np.sqrt(np.mean(np.square(a))))
    res = {"checkpoint": str(ckpt), "n_val_scans": len(files), "k_cameras": K_CAMERAS,
           "weight": base.weight, "stored_missing_heat": base.missing_heat, "rows": []}
    for mh in MISSING_HEATS:
        c, o = rms(np.concatenate(clean_err[mh])), rms(occl_err[mh])
        res["rows"].append({"missing_heat": mh, "clean_rmse_cm": c, "occluded_rmse_cm": o,
                            "occluded_placed": placed[mh], "occluded_inputs": len(occl_err[mh])})
        print(f"missing_heat {mh:<7g} clean {c:.3f} cm  occluded keypoint {o:.3f} cm "
              f"(placed {placed[mh]} of {len(occl_err[mh])})")
    label = Path(str(ckpt)).parent.name or Path(str(ckpt)).stem
    path = Path(out) if out else Path(__file__).parent / f"occlusion_placement_{label}.json"
    path.write_text(json.dumps(res, indent=1) + "\n")
    return res


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else None)
