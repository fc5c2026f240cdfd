"""Would the validation split choose a placement heat that helps an occluded keypoint?

The decoder places a keypoint from the others (the shape model's conditional mean) when
its heat is charged as `missing_heat` and that beats every heat mode. Training chooses
missing_heat on the validation scans, which are complete: all four candidate values
score the same there (the bundled model's fit report), so the choice falls to the
largest by rule and says nothing about occlusion. This script asks what the validation
split would choose if each of its scans were also scored under robustness's occlusions,
simulated on validation scans (never test ones): each keypoint's two main cameras
dropped in turn (drop_keypoint) and each lower camera row lost (row): per missing_heat,
the clean RMSE and, per fault, the affected keypoints' RMSE and how many were placed.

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
from semkp.robustness.faults import apply_fault, fault_rng
from semkp.robustness.run import Options
from semkp.shape.decode import find_candidates, search

#: Placement heats scored: training's four and six more willing ones (1: placing is free).
MISSING_HEATS = (1e-4, 1e-3, 1e-2, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0)
#: The occlusions, as robustness names them (conf/fault/default.yaml's severities).
FAULTS = ("drop_keypoint", "row")
#: Of those, the severities scored: the two main cameras, the lower rows.
SEVERITIES = ("2 cameras", "right_lower", "left_lower")


def main(ckpt: str, out: str | None = None) -> dict:
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("robustness", overrides=["progress=false", f"faults='{','.join(FAULTS)}'"])
    pred = load_model(ckpt)
    assert pred.decoder is not None, "the checkpoint has no shape decoder"
    opt = Options.from_config(cfg, pred.schema)
    faults = [f for f in opt.faults if f.severity in SEVERITIES]
    dm = datamodule_for_checkpoint(cfg.data, pred.meta)
    files = dm.files["val"]
    model, base = pred.decoder.model, pred.decoder.settings
    keys = ["clean"] + [f"{f.name} {f.severity}" for f in faults]
    sq = {(k, mh): [] for k in keys for mh in MISSING_HEATS}     # squared cm, scored keypoints
    placed = {(k, mh): 0 for k in keys for mh in MISSING_HEATS}  # scored keypoints placed
    for path in files:                                # loop over the validation scans
        scan = io.read_npz(path)
        truth = scan.keypoints.astype(np.float64)
        inputs = [("clean", scan, np.ones(scan.m, bool))]
        for f in faults:
            for x in apply_fault(scan, f, fault_rng(opt.seed, f, scan.name), opt.fault_settings):
                if x.affected.any():
                    inputs.append((f"{f.name} {f.severity}", x.scan, x.affected))
        for key, x, scored in inputs:
            rows = input_rows(x.n, scan.name, pred.n_points, pred.min_points, opt.seed)
            pts = torch.from_numpy(np.ascontiguousarray(x.points[rows], np.float32))[None]
            heat = pred.heat(pts)[0].float()
            cands = find_candidates(heat, pts[0], base)
            for mh in MISSING_HEATS:
                d = search(cands, model, replace(base, missing_heat=mh))
                err = np.linalg.norm(d.keypoints.astype(np.float64) - truth, axis=1) * 100.0
                sq[key, mh].extend((err[scored] ** 2).tolist())
                placed[key, mh] += int(d.placed[scored].sum())
    res = {"checkpoint": str(ckpt), "n_val_scans": len(files), "weight": base.weight,
           "stored_missing_heat": base.missing_heat, "rows": []}
    for key in keys:
        for mh in MISSING_HEATS:
            r = float(np.sqrt(np.mean(sq[key, mh])))
            res["rows"].append({"input": key, "missing_heat": mh, "rmse_cm": r,
                                "keypoints": len(sq[key, mh]), "placed": placed[key, mh]})
            print(f"{key:24s} missing_heat {mh:<7g} RMSE {r:.3f} cm "
                  f"(placed {placed[key, mh]} of {len(sq[key, mh])} keypoints)")
    label = Path(str(ckpt)).parent.name or Path(str(ckpt)).stem
    path = Path(out) if out else Path(__file__).parent / f"occlusion_placement_{label}.json"
    path.write_text(json.dumps(res, indent=1) + "\n")
    return res


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else None)
