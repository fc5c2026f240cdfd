"""Is a keypoint's confidence a usable uncertainty? AUROC, the calibrated threshold, spread.

    auroc(score, positive)            P(score of a positive > score of a negative)
    low_confidence_threshold(conf, err_cm)   the heat below which 90 % of the bad
                                      keypoints (error > 10 cm) fall
    keypoint_spread(views)            how far K answers for one keypoint scatter

Scores are "uncertainties" (higher = less sure): for the peak heat c that is 1 - c, for
the test-time spread the spread itself. A keypoint is bad when its error exceeds
`error_cm` (10 cm, the largest radius of the paper's PCK).
"""
from __future__ import annotations

import math

import numpy as np

#: A keypoint is "bad" beyond this error (cm).
BAD_ERROR_CM = 10.0
#: Share of the bad keypoints the calibrated threshold must flag.
FLAG_RECALL = 0.9


def auroc(score: np.ndarray, positive: np.ndarray) -> float:
    """Area under the ROC curve of `score` for the labels `positive` (same shape):
    the probability that a random positive scores higher than a random negative, ties
    counting one half (the Mann-Whitney U statistic / (n_pos n_neg)). NaN when either
    class is empty."""
    from scipy.stats import rankdata
    s = np.asarray(score, np.float64).ravel()
    y = np.asarray(positive, bool).ravel()
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        return math.nan
    ranks = rankdata(s)  # average ranks: ties count one half
    u = ranks[y].sum() - n_pos * (n_pos + 1) / 2.0
    return float(u / (n_pos * n_neg))


def low_confidence_threshold(confidence: np.ndarray, error_cm: np.ndarray,
                             error_limit_cm: float = BAD_ERROR_CM,
                             recall: float = FLAG_RECALL) -> dict:
    """The calibrated low-confidence threshold and what it does on the given keypoints.

    confidence, error_cm: any shape, one entry per keypoint (peak heat in [0, 1], cm).
    Rule: with c_(1) <= ... <= c_(N) the confidences of the N bad keypoints (error >
    error_limit_cm) and k = ceil(recall * N), the threshold is the midpoint of c_(k) and
    the next larger bad confidence (c_(k) + 1e-6 when there is none; clamped to [0, 1]):
    a cut that puts at least `recall` of the bad keypoints strictly below it, as
    `predict` flags `confidence < threshold`, and no other bad keypoint (ties with c_(k)
    fall below it too).

    Returns {threshold (None without bad keypoints), recall_achieved (share of bad
    keypoints below it), false_flag_rate (share of good keypoints below it), n_keypoints,
    n_bad, error_limit_cm, recall}."""
    c = np.asarray(confidence, np.float64).ravel()
    e = np.asarray(error_cm, np.float64).ravel()
    if c.shape != e.shape:
        raise ValueError(f"confidence {c.shape} and error {e.shape} differ in size")
    bad = e > error_limit_cm
    out = {"threshold": None, "recall_achieved": None, "false_flag_rate": None,
           "n_keypoints": int(c.size), "n_bad": int(bad.sum()),
           "error_limit_cm": float(error_limit_cm), "recall": float(recall)}
    if not bad.any():
        return out
    cb = np.sort(c[bad])
    k = max(1, math.ceil(recall * cb.size - 1e-9))  # 1-based rank; -1e-9: 0.9 * 10 is 9
    above = cb[cb > cb[k - 1]]
    t = (cb[k - 1] + above[0]) / 2.0 if above.size else cb[k - 1] + 1e-6
    t = float(min(max(t, 0.0), 1.0))
    good = ~bad
    out.update(threshold=t, recall_achieved=float((c[bad] < t).mean()),
               false_flag_rate=float((c[good] < t).mean()) if good.any() else None)
    return out


def keypoint_spread(views: np.ndarray) -> np.ndarray:
    """views (K, m, 3) metres: K answers for m keypoints -> (m,) metres, the root mean
    squared distance of the answers from their mean (0 for K = 1)."""
    v = np.asarray(views, np.float64)
    mean = v.mean(axis=0, keepdims=True)
    return np.sqrt(((v - mean) ** 2).sum(-1).mean(0))
