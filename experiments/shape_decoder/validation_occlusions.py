"""A checkpoint's validation scans, clean and under robustness's occlusions.

Shared by occlusion_placement.py and map_refine_validation.py: each keypoint's two main
cameras dropped in turn (drop_keypoint) and each lower camera row lost (row), simulated
on the validation split (never test scans) with robustness's settings
(conf/robustness.yaml, conf/fault/). The network runs once per input, its heat
mirror-averaged as predict's is.

    for key, scored, truth, heat, points in inputs(predictor): ...

key: "clean" or "FAULT SEVERITY"; scored (m,) bool: the keypoints the input scores (all
on a clean scan, the affected ones under a fault); truth (m, 3) metres; heat (n, m) and
points (n, 3): torch, the input rows the network saw.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Iterator

import numpy as np
import torch
from hydra import compose, initialize_config_dir

from semkp import io
from semkp.cli import CONF_DIR
from semkp.data import datamodule_for_checkpoint
from semkp.inference.predictor import input_rows
from semkp.robustness.faults import apply_fault, fault_rng
from semkp.robustness.run import Options

#: The occlusions, as robustness names them (conf/fault/default.yaml's severities).
FAULTS = ("drop_keypoint", "row")
#: Of those, the severities scored: the two main cameras, the lower rows.
SEVERITIES = ("2 cameras", "right_lower", "left_lower")


def setup(pred) -> tuple:
    """(robustness Options, the occlusion faults scored, the validation files, the input
    keys in order) for a predictor with a shape decoder."""
    assert pred.decoder is not None, "the checkpoint has no shape decoder"
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("robustness", overrides=["progress=false", f"faults='{','.join(FAULTS)}'"])
    opt = Options.from_config(cfg, pred.schema)
    faults = [f for f in opt.faults if f.severity in SEVERITIES]
    files = datamodule_for_checkpoint(cfg.data, pred.meta).files["val"]
    keys = ["clean"] + [f"{f.name} {f.severity}" for f in faults]
    return opt, faults, files, keys


def inputs(pred, opt, faults, files) -> Iterator[tuple]:
    """(key, scored, truth, heat, points) per input: every validation scan clean, then
    under each fault that reaches one of its keypoints."""
    for path in files:
        scan = io.read_npz(path)
        truth = scan.keypoints.astype(np.float64)
        todo = [("clean", scan, np.ones(scan.m, bool))]
        for f in faults:
            for x in apply_fault(scan, f, fault_rng(opt.seed, f, scan.name), opt.fault_settings):
                if x.affected.any():
                    todo.append((f"{f.name} {f.severity}", x.scan, x.affected))
        for key, x, scored in todo:
            rows = input_rows(x.n, scan.name, pred.n_points, pred.min_points, opt.seed)
            pts = torch.from_numpy(np.ascontiguousarray(x.points[rows], np.float32))[None]
            yield key, scored, truth, pred.heat(pts)[0].float(), pts[0]


def write_json(res: dict, ckpt: str, stem: str, out: str | None = None) -> Path:
    """res to OUT, or by default to STEM_LABEL.json beside this file (LABEL: the
    checkpoint's folder name, or its file stem for `pretrained`)."""
    label = Path(str(ckpt)).parent.name or Path(str(ckpt)).stem
    path = Path(out) if out else Path(__file__).parent / f"{stem}_{label}.json"
    path.write_text(json.dumps(res, indent=1) + "\n")
    return path
