"""Cache a checkpoint's heats on a split's scans, clean and with each keypoint's two main
cameras dropped (robustness's drop_keypoint, "2 cameras"), with the camera ids the
decoder's missing-camera reading needs, so that decoders can be compared without the
network.

    python experiments/occluded_tail/cache.py CKPT SPLIT OUT.pkl [OVERRIDE ...]   # SPLIT: val or test

OVERRIDEs go to conf/robustness.yaml's data, as for `python -m semkp.robustness`, e.g.
`synthetic@data.source.generator=walk_v5` for the walking herd's data set; its splits are
then the ones training holds out (semkp.data's DataModule).

Each input as robustness makes it (conf/robustness.yaml's seed and fault settings; the
input rows of semkp.inference, the mirror-averaged heat):
(scan name, key "clean" or "occluded", affected (m,) bool, truth (m, 3) float64 m,
points (n, 3) float32 m, heat (n, m) float16, camera (n,) int16).
"""
from __future__ import annotations

import pickle
import sys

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


def occluded(rows):
    """The occluded inputs of a cache's rows -> per input (scan name, the occluded keypoint j,
    truth (m, 3) m, heat (n, m) float32 tensor, points (n, 3) float32 tensor, camera ids (n,)
    int64), what the decoder takes."""
    for name, key, aff, truth, pts, heat, cam in rows:
        if key == "occluded":
            yield (name, int(np.flatnonzero(aff)[0]), truth, torch.from_numpy(heat.astype(np.float32)),
                   torch.from_numpy(pts), cam.astype(np.int64))


# the size of an occluded keypoint's hole, cm: the nearest remaining point to the truth
HOLE_BINS = ((0, 1), (1, 2), (2, 4), (4, 100))


def rms(errors) -> float:
    """errors (N,) cm -> their root mean square (NaN for none)."""
    e = np.asarray(errors, np.float64)
    return float(np.sqrt(np.mean(e ** 2))) if e.size else float("nan")


def main(ckpt: str, split: str, out: str, *overrides: str) -> None:
    torch.set_num_threads(1)
    pred = load_model(ckpt)
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("robustness", overrides=["progress=false", "faults=drop_keypoint", *overrides])
    opt = Options.from_config(cfg, pred.schema)
    fault = next(f for f in opt.faults if f.severity == "2 cameras")
    files = datamodule_for_checkpoint(cfg.data, pred.meta).files[split]
    rows = []
    for path in files:
        scan = io.read_npz(path)
        truth = scan.keypoints.astype(np.float64)
        todo = [("clean", scan, np.ones(scan.m, bool))]
        todo += [("occluded", x.scan, x.affected)
                 for x in apply_fault(scan, fault, fault_rng(opt.seed, fault, scan.name), opt.fault_settings)
                 if x.affected.any()]
        for key, s, affected in todo:
            sel = input_rows(s.n, scan.name, pred.n_points, pred.min_points, opt.seed)
            pts = torch.from_numpy(np.ascontiguousarray(s.points[sel], np.float32))
            with torch.inference_mode():
                heat = pred.heat(pts[None])[0].float()
            rows.append((scan.name, key, affected, truth, pts.numpy(), heat.half().numpy(),
                         s.camera[sel].astype(np.int16)))
    pickle.dump(rows, open(out, "wb"))
    print(f"{ckpt}: {len(rows)} inputs of {len(files)} {split} scans -> {out}")


if __name__ == "__main__":
    main(*sys.argv[1:])
