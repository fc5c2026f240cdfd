"""Exploration (validation scans only): the joint refinement's variance tau with the heat
fit and the missing-camera reading on, on clean and occluded validation inputs.

    python experiments/shape_decoder/tau_after_fit_validation.py CKPT

Inputs: every validation scan clean, each keypoint's two main cameras dropped in turn
(drop_keypoint "2 cameras"), and each lower camera row lost (row right_lower /
left_lower), as validation_occlusions.py simulates them. Each input is decoded by the
checkpoint's decoder with its camera ids at each tau of TAUS; "scaled" also sets the
lost keypoint's weight to tau / (stored tau / stored weight), so that a keypoint left to
the shape model keeps the variance it has today. Printed per tau: the clean RMSE, the
occluded keypoint's RMSE and its ratio to the same keypoints' clean RMSE, and the lost
rows' leg tops.
"""
from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np
import torch

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from semkp import io                                   # noqa: E402
from semkp.inference import load_model                  # noqa: E402
from semkp.inference.predictor import input_rows        # noqa: E402
from semkp.robustness.faults import apply_fault, fault_rng  # noqa: E402
from semkp.shape.decode import decode_scan              # noqa: E402
from validation_occlusions import SEVERITIES, setup     # noqa: E402

TAUS = (1e-4, 2e-4, 5e-4, 1e-3)


def inputs(pred):
    opt, faults, files, _ = setup(pred)
    for path in files:
        scan = io.read_npz(path)
        todo = [("clean", scan, np.ones(scan.m, bool))]
        for f in faults:
            for x in apply_fault(scan, f, fault_rng(opt.seed, f, scan.name), opt.fault_settings):
                if x.affected.any() and f.severity in SEVERITIES:
                    todo.append((f"{f.name} {f.severity}", x.scan, x.affected))
        for key, x, scored in todo:
            rows = input_rows(x.n, scan.name, pred.n_points, pred.min_points, opt.seed)
            pts = torch.from_numpy(np.ascontiguousarray(x.points[rows], np.float32))
            yield key, scored, scan.keypoints.astype(np.float64), pred.heat(pts[None])[0].float(), pts, \
                np.asarray(x.camera)[rows]


def main() -> None:
    torch.set_num_threads(1)
    pred = load_model(sys.argv[1])
    dec = pred.decoder
    s0 = replace(dec.settings, missing_cameras=True)
    loose = s0.shape_refine / s0.missing_weight
    arms = [(f"tau {t:g}", replace(s0, shape_refine=t)) for t in TAUS]
    arms += [(f"tau {t:g} scaled", replace(s0, shape_refine=t, missing_weight=min(1.0, t / loose)))
             for t in TAUS if t != s0.shape_refine]
    err = {a: {} for a, _ in arms}
    for key, scored, truth, heat, pts, cam in inputs(pred):
        for a, s in arms:
            X = decode_scan(heat, pts, dec.model, s, cam).keypoints
            e = np.linalg.norm(X - truth, axis=1) * 100
            err[a].setdefault(key, []).append(np.where(scored, e, np.nan))
    print(f"{sys.argv[1]}: stored tau {s0.shape_refine:g}, missing_weight {s0.missing_weight:g}\n")
    print("| arm | clean RMSE | occluded keypoint | x clean | lost rows' leg tops R / L |\n|---|---|---|---|---|")
    rms = lambda v: float(np.sqrt(np.nanmean(np.square(v))))
    for a, _ in arms:
        clean = np.stack(err[a]["clean"])                            # (scans, m)
        occ = np.stack(err[a]["drop_keypoint 2 cameras"])            # (scans * m, m), one scored each
        n_scans, m = clean.shape
        occ_kp = occ[np.isfinite(occ)]
        clean_same = np.repeat(clean, occ.shape[0] // n_scans, axis=0)[np.isfinite(occ)]
        rows = [rms(np.stack(err[a][k])) for k in ("row right_lower", "row left_lower")]
        print(f"| {a} | {rms(clean):.3f} | {rms(occ_kp):.3f} | x{rms(occ_kp) / rms(clean_same):.3f} | "
              f"{rows[0]:.2f} / {rows[1]:.2f} |")


if __name__ == "__main__":
    main()
