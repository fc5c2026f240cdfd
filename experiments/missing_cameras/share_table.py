"""Exploration (validation scans only): which keypoints a scan's missing cameras saw.

    python experiments/missing_cameras/share_table.py [CKPT]

From the clean validation scans: each keypoint's expected share of its points within
10 cm per camera (the mean over scans). Under each occlusion fault of the validation
inputs (experiments/shape_decoder/validation_occlusions.py's faults), a keypoint's
expected loss is the sum of those shares over the cameras the faulted scan misses.
Printed: how well the expected loss tells the affected keypoints (robustness's rule) from
the others, and, for comparison, the share the same scan's own clean counts give.
"""
import sys

import numpy as np

sys.path.insert(0, "/work/main/experiments/shape_decoder")
from semkp import io
from semkp.inference import load_model
from semkp.robustness.camera_faults import neighbourhood_counts
from semkp.robustness.faults import apply_fault, fault_rng
from validation_occlusions import setup


def auroc(pos, neg):
    v = np.concatenate([pos, neg])
    r = v.argsort(kind="stable").argsort() + 1
    return (r[:len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg))


pred = load_model(sys.argv[1] if len(sys.argv) > 1 else "pretrained")
opt, faults, files, keys = setup(pred)
ALL = np.arange(17)
shares, scans = [], []
for path in files:
    scan = io.read_npz(path)
    ids, counts = neighbourhood_counts(scan, 0.10)
    full = np.zeros((scan.m, 17))
    full[:, ids] = counts
    shares.append(full / np.maximum(full.sum(1, keepdims=True), 1))
    scans.append(scan)
    print(scan.name, "cameras present:", len(ids))
S = np.stack(shares)                       # (scans, m, 17)
E = S.mean(0)
print("expected share per keypoint (top 3 cameras):")
for j in range(E.shape[0]):
    top = np.argsort(-E[j])[:3]
    print(f"  kp{j}: " + ", ".join(f"cam {c} {E[j, c]:.2f} (sd {S[:, j, c].std():.2f})" for c in top))
for f in faults:
    pos, neg, pos_own, neg_own = [], [], [], []
    for scan, own in zip(scans, shares):
        for x in apply_fault(scan, f, fault_rng(opt.seed, f, scan.name), opt.fault_settings):
            missing = np.setdiff1d(ALL, np.unique(x.scan.camera))
            loss = E[:, missing].sum(1)
            own_loss = own[:, missing].sum(1)
            pos += list(loss[x.affected]); neg += list(loss[~x.affected])
            pos_own += list(own_loss[x.affected]); neg_own += list(own_loss[~x.affected])
    pos, neg = np.array(pos), np.array(neg)
    print(f"{f.name} {f.severity}: affected {len(pos)}, others {len(neg)}; expected loss median "
          f"{np.median(pos):.2f} / {np.median(neg):.2f}, AUROC {auroc(pos, neg):.3f}; "
          f"share >= 0.25 flags {np.mean(pos >= 0.25):.2f} / {np.mean(neg >= 0.25):.2f}; "
          f">= 0.4 {np.mean(pos >= 0.4):.2f} / {np.mean(neg >= 0.4):.2f}")
