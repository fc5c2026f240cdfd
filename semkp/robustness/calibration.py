"""The `calibrate` mode of `python -m semkp.robustness`: the low-confidence threshold.

This module holds the calibration of a checkpoint's low-confidence threshold:
`calibrate_predictor` applies the threshold rule (semkp.inference.uncertainty.
low_confidence_threshold) to every keypoint of every clean and faulted input of a set of
scans, `store_calibration` writes the result into the checkpoint's meta atomically, and
`calibration_line` describes it in one line.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from semkp.robustness.faults import FAULTS
from semkp.inference import Predictor
from semkp.robustness.outputs import _json_safe
from semkp.robustness.run import CLEAN, Options, run_faults
from semkp.inference.uncertainty import low_confidence_threshold


# ----------------------------------------------------------------------------- calibrate
def calibrate_predictor(predictor: Predictor, scan_paths: Sequence[Path], opt: Options,
                        what: str = "validation scans", log=print) -> dict:
    """The threshold rule (semkp.inference.uncertainty.low_confidence_threshold) on every keypoint
    of every input (clean and faulted) of `scan_paths`; returns its dict plus what it
    was measured on (plain values, for the checkpoint's meta)."""
    (records,), _ = run_faults([predictor], scan_paths, opt, log)
    e = np.concatenate([r.errors for r in records])
    c = np.concatenate([r.confidence for r in records])
    res = low_confidence_threshold(c, e, opt.error_cm, opt.recall)
    res.update(scans=what, n_scans=len({r.scan for r in records}), n_inputs=len(records),
               faults=sorted({r.fault for r in records} - {CLEAN.name}, key=lambda f: (
                   FAULTS.index(f) if f in FAULTS else 99)),
               method=opt.method, seed=opt.seed,
               rule=f"peak heat below which {100 * opt.recall:g} % of the keypoints with "
                    f"error > {opt.error_cm:g} cm fall (pooled over clean and faulted inputs)")
    return res


def store_calibration(ckpt_path: str | Path, calibration: Mapping) -> None:
    """Write the calibrated threshold into a checkpoint's meta, atomically: meta
    `low_confidence` (the threshold; left out when there was none) and
    `low_confidence_calibration` (the details). The rest of the file is unchanged."""
    from semkp.inference import update_checkpoint_meta
    threshold = calibration.get("threshold")
    update_checkpoint_meta(
        ckpt_path,
        {"low_confidence_calibration": _json_safe(dict(calibration)),
         **({} if threshold is None else {"low_confidence": float(threshold)})},
        remove=("low_confidence",) if threshold is None else (),
        bundle_problem="a bundled-weights file is not calibrated in place (it may be the "
                       "model installed with semkp); calibrate a checkpoint of semkp.train, "
                       "e.g. one fine-tuned from it with init_from=")


def calibration_line(label: str, cal: Mapping) -> str:
    if cal.get("threshold") is None:
        return (f"calibrate: {label}: no keypoint with error > {cal['error_limit_cm']:g} cm in "
                f"{cal['n_keypoints']} keypoints of {cal['n_scans']} scan(s), {cal['scans']}: no "
                "threshold stored (predict keeps 0.6)")
    others = ("no keypoint had a smaller error" if cal["false_flag_rate"] is None else
              f"{100 * cal['false_flag_rate']:.0f} % of the {cal['n_keypoints'] - cal['n_bad']} other keypoint(s)")
    return (f"calibrate: {label}: low_confidence = {cal['threshold']:.4f} (flags "
            f"{100 * cal['recall_achieved']:.0f} % of the {cal['n_bad']} keypoints with error > "
            f"{cal['error_limit_cm']:g} cm; {others}; {cal['n_inputs']} inputs of "
            f"{cal['n_scans']} scan(s), {cal['scans']})")
