"""The scan flags' AUROC on the transfer benchmark's out-of-distribution union at limits
below 10 cm (with today's decoder no scan of it is 8 cm off).

    python experiments/heat_fit/union_limits.py experiments/transfer/v5_mirror_heat_fit_thirteenth/raw

Per checkpoint (raw/*.npz of a transfer run): the per-scan RMSE (shape decoder) of the 20
out-of-distribution collections pooled, and at 4, 5 and 6 cm how many scans lie beyond
and the AUROC of the plausibility, the lowest peak heat and d2 as their flag
(semkp.transfer.run.union_flags).
"""
import sys
from pathlib import Path

import numpy as np

from semkp.transfer.collections import FACTORS, REFERENCE
from semkp.transfer.run import _load_raw, union_flags

for p in sorted(Path(sys.argv[1]).glob("*.npz")):
    raw = _load_raw(p, FACTORS, None)
    e = np.concatenate([raw[f.name]["errors"]["shape"] for f in FACTORS if f.name != REFERENCE])
    r = np.sqrt((e ** 2).mean(1))
    print(f"{p.stem}: {len(r)} scans, RMSE max {r.max():.2f} p95 {np.percentile(r, 95):.2f} "
          f"p99 {np.percentile(r, 99):.2f} cm")
    for lim in (4.0, 5.0, 6.0):
        u = union_flags({p.stem: raw}, FACTORS, limit_cm=lim)[p.stem]
        print(f"  > {lim:g} cm: {u['n_bad']} scans; AUROC plausibility {u['auroc_plausibility']:.3f}, "
              f"lowest peak heat {u['auroc_peak_heat']:.3f}, d2 {u['auroc_shape_d2']:.3f}")
