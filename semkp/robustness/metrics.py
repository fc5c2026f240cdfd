"""The numbers of `python -m semkp.robustness`: one summary row per fault and severity.

This module holds what is computed from the scored inputs (`Record`s of
semkp.robustness.run): `summarize` gives, per (fault, severity), the RMSE of all and of
the affected keypoints (and of the same keypoints clean), PCK, mean peak heat, the share
flagged below the low-confidence threshold and the AUROC of 1 - peak heat for large
errors (and the TTA numbers), and for the affected keypoints their RMSE over the clean
one with a bootstrap interval over scans (`ratio_interval`), and with a shape model
the mean plausibility and its AUROC for telling the faulted inputs from the clean ones;
`input_flags` pools every input for the plausibility as a flag of bad inputs;
`goal_lines` checks the occluded keypoints against the issue's goal; `_f` formats a number or n/a for those lines and the tables.
"""
from __future__ import annotations

import math
from collections import Counter
from typing import Mapping, Sequence

import numpy as np

from semkp.robustness.run import CLEAN, DEFAULT_PCK_CM, Record
from semkp.inference.bootstrap import LEVEL, N_BOOT, scan_interval
from semkp.inference.uncertainty import BAD_ERROR_CM, FLAG_RECALL, auroc

# ----------------------------------------------------------------------------- numbers
def _nan(v) -> float:
    return float(v) if v is not None else math.nan


def summarize(records: Sequence[Record], threshold: float, pck_cm: Sequence[float] = DEFAULT_PCK_CM,
              error_cm: float = BAD_ERROR_CM, notes: Mapping | None = None) -> list[dict]:
    """One row per (fault, severity), in the order of the records (clean first): the
    numbers of the module docstring. NaN where a set is empty (no affected keypoint,
    or only one class for the AUROC)."""
    clean = {r.scan: r for r in records if r.fault == CLEAN.name}
    groups: dict[tuple, list[Record]] = {}
    for r in records:
        groups.setdefault((r.fault, r.severity), []).append(r)
    rows = []
    for (fault, severity), rs in groups.items():
        e = np.concatenate([r.errors for r in rs])
        c = np.concatenate([r.confidence for r in rs])
        a = np.concatenate([r.affected for r in rs])
        ce = np.concatenate([clean[r.scan].errors[r.affected] for r in rs if r.scan in clean])
        cc = np.concatenate([clean[r.scan].confidence[r.affected] for r in rs if r.scan in clean])
        rms = lambda v: float(np.sqrt(np.mean(v ** 2))) if v.size else math.nan
        mean = lambda v: float(np.mean(v)) if v.size else math.nan
        row = {"fault": fault, "severity": severity, "level": rs[0].level,
               "inputs": len(rs), "scans": len({r.scan for r in rs}),
               "keypoints": int(e.size), "affected": int(a.sum()),
               "rmse_all_cm": rms(e), "rmse_affected_cm": rms(e[a]),
               "rmse_affected_clean_cm": rms(ce),
               **{f"pck{float(p):g}": mean((e <= p).astype(float)) for p in pck_cm},
               "heat_affected": mean(c[a]), "heat_affected_clean": mean(cc),
               "flagged_affected": mean((c[a] < threshold).astype(float)),
               "flagged_all": mean((c < threshold).astype(float)),
               "auroc": auroc(1.0 - c, e > error_cm)}
        if rs[0].tta_errors is not None:
            te = np.concatenate([r.tta_errors for r in rs])
            tc = np.concatenate([r.tta_confidence for r in rs])
            sp = np.concatenate([r.spread for r in rs])
            row.update(tta_rmse_all_cm=rms(te), tta_rmse_affected_cm=rms(te[a]),
                       tta_auroc_heat=auroc(1.0 - tc, te > error_cm),
                       tta_auroc_spread=auroc(sp, te > error_cm))
        if a.any() and ce.size:
            row.update(ratio_interval([r for r in rs if r.scan in clean], clean))
        if rs[0].plausibility is not None:
            pl = np.array([r.plausibility for r in rs], np.float64)
            row["plausibility_mean"] = mean(pl)
            if fault != CLEAN.name and clean:
                # does the fault make a scan less plausible than the clean scans are?
                cl = np.array([r.plausibility for r in clean.values()], np.float64)
                row["auroc_plausibility_vs_clean"] = auroc(np.concatenate([pl, cl]), np.concatenate(
                    [np.ones(pl.size, bool), np.zeros(cl.size, bool)]))
        row["notes"] = dict((notes or {}).get((fault, severity), {}))
        rows.append(row)
    return rows


def input_flags(records: Sequence[Record], limit_cm: float | None = None) -> dict | None:
    """How well a per-input score flags inputs (clean and faulted together) whose RMSE
    over all keypoints exceeds limit_cm: semkp.inference.evaluate.scan_flags (the
    plausibility against the lowest peak heat). None without a shape model."""
    from semkp.inference.evaluate import BAD_SCAN_CM, scan_flags
    if not records or records[0].plausibility is None:
        return None
    limit = BAD_SCAN_CM if limit_cm is None else limit_cm
    rmse = np.array([np.sqrt(np.mean(r.errors ** 2)) for r in records])
    out = scan_flags(rmse, np.stack([r.confidence for r in records]),
                     np.array([r.plausibility for r in records], np.float64), limit)
    # where the bad inputs come from: a flag's AUROC means little without it (a union
    # whose bad inputs are all one fault measures the flag on that fault only)
    bad_by = Counter(f"{r.fault} {r.severity}" for r, e in zip(records, rmse) if e > limit)
    out["bad_by_fault"] = dict(sorted(bad_by.items()))
    return out


def affected_sums(rs: Sequence[Record], reference: Sequence[Record]) -> tuple[list[str], np.ndarray,
                                                                            np.ndarray, np.ndarray]:
    """Per scan, over the affected keypoints of `rs`: the sum of squared errors of `rs`, of
    `reference` (one record per record of rs, the same input or its clean scan) and the
    count -> (scans sorted, sq (S,), ref_sq (S,), n (S,)). What a bootstrap over scans
    resamples: every input of a scan together (its faulted inputs share its animal)."""
    scans = sorted({r.scan for r in rs})
    at = {s: i for i, s in enumerate(scans)}
    sq, ref_sq, n = (np.zeros(len(scans)) for _ in range(3))
    for r, c in zip(rs, reference):  # one row of sums per scan (records, not points)
        i, a = at[r.scan], r.affected
        sq[i] += float(np.sum(r.errors[a] ** 2))
        ref_sq[i] += float(np.sum(c.errors[a] ** 2))
        n[i] += int(a.sum())
    return scans, sq, ref_sq, n


def ratio_interval(rs: Sequence[Record], clean: Mapping[str, Record], n_boot: int = N_BOOT,
                   seed: int = 0, level: float = LEVEL) -> dict:
    """The affected keypoints' RMSE over the same keypoints' clean RMSE, and its `level`
    percentile-bootstrap interval resampling scans (affected_sums). The ratio is the
    occlusion goal's number; on a few dozen scans its interval spans about +-0.1-0.2,
    which says how far a ratio near the goal is from it. rs: the records of one
    (fault, severity) whose scan is in `clean` -> {ratio_affected, ratio_affected_low,
    ratio_affected_high}; NaN where there is nothing to resample."""
    scans, sq, csq, n = affected_sums(rs, [clean[r.scan] for r in rs])
    nan = {"ratio_affected": math.nan, "ratio_affected_low": math.nan, "ratio_affected_high": math.nan}
    if not n.sum() or not csq.sum():
        return nan
    # both RMSEs are over the same keypoints, so their counts cancel in the ratio
    ratio = lambda idx: np.sqrt(sq[idx].sum(-1) / csq[idx].sum(-1))
    # a resample of unaffected scans only has no ratio: left out of the interval
    low, high = scan_interval(ratio, len(scans), n_boot, seed, level)
    return {"ratio_affected": float(ratio(np.arange(len(scans)))),
            "ratio_affected_low": float(low), "ratio_affected_high": float(high)}


def goal_lines(rows: Sequence[dict], recall: float = FLAG_RECALL) -> list[str]:
    """How far the occluded keypoints (drop_keypoint) are from the issue's goal: error
    <= 1.5 x clean and >= 90 % flagged."""
    out = []
    for r in rows:
        if r["fault"] != "drop_keypoint" or not r["affected"]:
            continue
        ratio = r["rmse_affected_cm"] / r["rmse_affected_clean_cm"] if r["rmse_affected_clean_cm"] else math.nan
        ok = ratio <= 1.5 and r["flagged_affected"] >= recall
        span = (f", 95 % interval {_f(r['ratio_affected_low'])}-{_f(r['ratio_affected_high'])} over scans"
                if "ratio_affected_low" in r else "")
        out.append(f"drop_keypoint, {r['severity']}: occluded error {_f(r['rmse_affected_cm'], 1)} cm "
                   f"= {ratio:.2f} x clean {_f(r['rmse_affected_clean_cm'], 1)} cm{span} (goal <= 1.5), "
                   f"{100 * r['flagged_affected']:.0f} % flagged (goal >= {100 * recall:.0f} %): "
                   f"{'met' if ok else 'not met'}")
    return out


def _f(v, d=2) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{d}f}"
