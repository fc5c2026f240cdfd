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
import sys
from dataclasses import replace

import numpy as np

from semkp.inference import load_model
from semkp.shape.decode import find_candidates, search
from validation_occlusions import inputs, setup, write_json

#: Placement heats scored: training's four and six more willing ones (1: placing is free).
MISSING_HEATS = (1e-4, 1e-3, 1e-2, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0)


def main(ckpt: str, out: str | None = None) -> dict:
    pred = load_model(ckpt)
    opt, faults, files, keys = setup(pred)
    model, base = pred.decoder.model, pred.decoder.settings
    sq = {(k, mh): [] for k in keys for mh in MISSING_HEATS}     # squared cm, scored keypoints
    placed = {(k, mh): 0 for k in keys for mh in MISSING_HEATS}  # scored keypoints placed
    for key, scored, truth, heat, pts in inputs(pred, opt, faults, files):
        cands = find_candidates(heat, pts, base)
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
    write_json(res, ckpt, "occlusion_placement", out)
    return res


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else None)
