"""Percentile-bootstrap intervals over scans: how far a number measured on a few dozen
scans is from noise.

A statistic of a test set (an RMSE, a difference of two RMSEs over the same scans, a
ratio of a faulted to a clean RMSE) is computed for resamples of its scans (with
replacement, a scan's keypoints together) and the interval is the resamples'
percentiles. Used by semkp.transfer.paired (decoder against refined per collection),
semkp.robustness.metrics.ratio_interval (the occlusion ratio) and the shape decoder's
experiments.

    scan_interval(stat, n_scans) -> (low, high)
      stat: index array (n_boot, n_scans) of scan rows -> (n_boot,) statistic values
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

#: Resamples: the interval's ends move by ~0.01 cm between seeds at 2000.
N_BOOT = 2000
#: Two-sided coverage.
LEVEL = 0.95


def scan_interval(stat: Callable[[np.ndarray], np.ndarray], n_scans: int, n_boot: int = N_BOOT,
                  seed: int = 0, level: float = LEVEL) -> tuple[float, float]:
    """The `level` percentile interval of `stat` over `n_boot` resamples of `n_scans`
    scans. Resamples where the statistic is not finite (e.g. a ratio over resampled scans
    that hold none of the keypoints it divides by) are left out; (nan, nan) if none is."""
    idx = np.random.default_rng(seed).integers(0, int(n_scans), (int(n_boot), int(n_scans)))
    with np.errstate(invalid="ignore", divide="ignore"):
        boot = np.asarray(stat(idx), dtype=np.float64)
    boot = boot[np.isfinite(boot)]
    if not boot.size:
        return math.nan, math.nan
    tail = 100.0 * (1.0 - level) / 2.0
    low, high = np.percentile(boot, [tail, 100.0 - tail])
    return float(low), float(high)
