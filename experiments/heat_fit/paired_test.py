"""Paired difference of two evaluate per_scan.csv files' shape RMSE (the default test of a
pre-registered test): bootstrap over scans (4000 draws, seed 0).

    python experiments/heat_fit/paired_test.py BASE/per_scan.csv CANDIDATE/per_scan.csv
"""
import csv, sys, numpy as np
def load(p):
    rows = list(csv.DictReader(open(p)))
    cols = [c for c in rows[0] if c.startswith("shape_err_cm_")]
    return {r["scan"]: np.array([float(r[c]) for c in cols]) for r in rows}
a, b = load(sys.argv[1]), load(sys.argv[2])
keys = sorted(a)
A = np.stack([a[k] for k in keys]); B = np.stack([b[k] for k in keys])
rm = lambda E: np.sqrt((E ** 2).mean())
rng = np.random.default_rng(0)
d = [rm(B[i]) - rm(A[i]) for i in (rng.integers(0, len(keys), len(keys)) for _ in range(4000))]
print(f"{rm(A):.3f} -> {rm(B):.3f}  diff {rm(B) - rm(A):+.3f} [{np.percentile(d, 2.5):+.3f}, {np.percentile(d, 97.5):+.3f}]  scans changed {int((np.abs(A - B).max(1) > 1e-6).sum())}")
