"""The joint refinement's variance on validation scans only: clean and under occlusions.

    python experiments/shape_decoder/map_refine_validation.py CKPT [OUT.json]

The decoder's last step (DecoderSettings.shape_refine = tau, ShapeModel.map_refine)
moves the searched keypoints together towards the most probable animal. Training
chooses tau on the clean validation scans; this script shows what those scans and the
same scans under robustness's occlusions (each keypoint's two main cameras dropped in
turn, each lower camera row lost; simulated on validation scans, never test ones) say
at every tau of semkp.shape.fit.SHAPE_REFINE_GRID: the RMSE of the scored keypoints
(all on clean scans, the affected ones under a fault). The network runs once per input
(mirror-averaged heat, as predict's); the search runs once per input, the refinement
once per tau. Writes OUT.json (default map_refine_validation_LABEL.json beside this
file, LABEL from CKPT's folder name).
"""
import sys
from dataclasses import replace

import numpy as np

from semkp.inference import load_model
from semkp.shape.decode import find_candidates, search
from semkp.shape.fit import SHAPE_REFINE_GRID
from validation_occlusions import inputs, setup, write_json


def main(ckpt: str, out: str | None = None) -> dict:
    pred = load_model(ckpt)
    opt, faults, files, keys = setup(pred)
    model = pred.decoder.model
    base = replace(pred.decoder.settings, shape_refine=0.0)
    sq = {(k, t): [] for k in keys for t in SHAPE_REFINE_GRID}   # squared cm, scored keypoints
    for key, scored, truth, heat, pts in inputs(pred, opt, faults, files):
        searched = search(find_candidates(heat, pts, base), model, base).keypoints
        for t in SHAPE_REFINE_GRID:
            err = np.linalg.norm(model.map_refine(searched, t) - truth, axis=1) * 100.0
            sq[key, t].extend((err[scored] ** 2).tolist())
    res = {"checkpoint": str(ckpt), "n_val_scans": len(files), "weight": base.weight,
           "missing_heat": base.missing_heat, "stored_shape_refine": pred.decoder.settings.shape_refine,
           "rows": []}
    for key in keys:
        for t in SHAPE_REFINE_GRID:
            r = float(np.sqrt(np.mean(sq[key, t])))
            res["rows"].append({"input": key, "shape_refine": t, "rmse_cm": r, "keypoints": len(sq[key, t])})
            print(f"{key:24s} shape_refine {t:<7g} RMSE {r:.3f} cm ({len(sq[key, t])} keypoints)")
    write_json(res, ckpt, "map_refine_validation", out)
    return res


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else None)
