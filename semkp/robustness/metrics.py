"""The numbers of `python -m semkp.robustness`: one summary row per fault and severity.

This module holds what is computed from the scored inputs (`Record`s of
semkp.robustness.run): `summarize` gives, per (fault, severity), the RMSE of all and of
the affected keypoints (and of the same keypoints clean), PCK, mean peak heat, the share
flagged below the low-confidence threshold and the AUROC of 1 - peak heat for large
errors (and the TTA numbers); `goal_lines` checks the occluded keypoints against the
issue's goal; `_f` formats a number or n/a for those lines and the tables.
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from semkp.robustness.run import CLEAN, DEFAULT_PCK_CM, Record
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
        row["notes"] = dict((notes or {}).get((fault, severity), {}))
        rows.append(row)
    return rows


def goal_lines(rows: Sequence[dict], recall: float = FLAG_RECALL) -> list[str]:
    """How far the occluded keypoints (drop_keypoint) are from the issue's goal: error
    <= 1.5 x clean and >= 90 % flagged."""
    out = []
    for r in rows:
        if r["fault"] != "drop_keypoint" or not r["affected"]:
            continue
        ratio = r["rmse_affected_cm"] / r["rmse_affected_clean_cm"] if r["rmse_affected_clean_cm"] else math.nan
        ok = ratio <= 1.5 and r["flagged_affected"] >= recall
        out.append(f"drop_keypoint, {r['severity']}: occluded error {_f(r['rmse_affected_cm'], 1)} cm "
                   f"= {ratio:.2f} x clean {_f(r['rmse_affected_clean_cm'], 1)} cm (goal <= 1.5), "
                   f"{100 * r['flagged_affected']:.0f} % flagged (goal >= {100 * recall:.0f} %): "
                   f"{'met' if ok else 'not met'}")
    return out


def _f(v, d=2) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{d}f}"
