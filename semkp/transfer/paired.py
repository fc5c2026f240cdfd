"""Is one extraction better than another on a collection, or is the difference noise?

A transfer collection holds a couple of dozen scans, and two extractions decoding the
same heats differ on a few of them: a difference of a few tenths of a centimetre in
RMSE can come from one scan. `paired_difference` resamples the scans (the same scans
for both extractions: the pairing removes what the scans share) and says whether the
difference's 95 % interval excludes zero.

    a, b (S, m) errors, cm, the same S scans and m keypoints
      -> {"diff_cm": RMSE(b) - RMSE(a), "low_cm", "high_cm": its bootstrap interval,
          "verdict": "better" (b lower, interval below 0) | "worse" | "unresolved"}
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from semkp.errors import SemkpError
from semkp.inference.bootstrap import LEVEL, N_BOOT, scan_interval


def _rmse(e: np.ndarray) -> np.ndarray:
    """RMSE over the last two axes (scans, keypoints)."""
    return np.sqrt(np.mean(e ** 2, axis=(-2, -1)))


def paired_difference(a: np.ndarray, b: np.ndarray, n_boot: int = N_BOOT, seed: int = 0,
                      level: float = LEVEL) -> dict:
    """RMSE(b) - RMSE(a) over the same scans, with a percentile bootstrap interval that
    resamples scans (all keypoints of a scan together). `b` is called better when the
    whole interval lies below zero, worse when above, else unresolved."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.ndim != 2 or a.shape != b.shape or a.shape[0] < 1:
        raise SemkpError(f"paired_difference: expected two (scans, keypoints) arrays of one "
                         f"shape, got {a.shape} and {b.shape}")
    if not 0.0 < level < 1.0:
        raise SemkpError(f"paired_difference: level={level}, expected in (0, 1)")
    diff = float(_rmse(b) - _rmse(a))
    low, high = scan_interval(lambda idx: _rmse(b[idx]) - _rmse(a[idx]), a.shape[0], n_boot, seed, level)
    verdict = "better" if high < 0.0 else "worse" if low > 0.0 else "unresolved"
    return {"diff_cm": diff, "low_cm": low, "high_cm": high, "verdict": verdict}


def tally(rows: Sequence[dict]) -> dict:
    """Counts of each verdict and the mean difference over `rows` (paired_difference's)."""
    out = {v: sum(r["verdict"] == v for r in rows) for v in ("better", "worse", "unresolved")}
    out["mean_diff_cm"] = float(np.mean([r["diff_cm"] for r in rows])) if rows else float("nan")
    out["lower_point_estimate"] = sum(r["diff_cm"] < 0.0 for r in rows)
    return out
