"""The numbers in a table's cells (mean ± sd over seeds, FAILED / MISSING) and picking
and ordering the jobs of a cell."""
from __future__ import annotations

import numpy as np

from semkp.report.jobs import Job
from semkp.report.reading import _epochs_of


def _stat(values: list[float], scale: float = 1.0, digits: int = 2) -> str:
    if not values:
        return ""
    v = np.asarray(values) * scale
    if len(v) == 1:
        return f"{v[0]:.{digits}f}"
    return f"{v.mean():.{digits}f} ± {v.std(ddof=1):.{digits}f} (n={len(v)})"


def cell_values(jobs: list[Job], key: str) -> list[float]:
    """`key` of the ok jobs of a cell that logged it (one value per seed)."""
    return [j.final[key] for j in jobs if j.status == "ok" and key in j.final]


def cell_text(jobs: list[Job], key: str, scale: float = 1.0, digits: int = 2) -> str:
    """mean ± sd of `key` over the ok jobs of a cell; FAILED / MISSING when none is. The
    others of a partly done cell are named: "(1 of 3 FAILED, 1 of 3 not run)"."""
    if not jobs:
        return "MISSING"
    vals = cell_values(jobs, key)
    bad = [j for j in jobs if j.status != "ok"]
    if not vals:
        kinds = {j.status for j in jobs}
        if kinds == {"missing"}:
            return "MISSING"
        return "INCOMPLETE" if kinds <= {"incomplete", "missing"} else "FAILED"  # running, or killed
    text = _stat(vals, scale, digits)
    if bad:  # say which: a failed seed is not one still running or never started
        kinds = [("failed", "FAILED"), ("incomplete", "incomplete"), ("missing", "not run")]
        said = [f"{k} of {len(jobs)} {word}" for s, word in kinds if (k := sum(j.status == s for j in bad))]
        text += f" ({', '.join(said)})" if said else ""
    return text


def _order(values, preferred):
    values = set(values)
    return [v for v in preferred if v in values] + sorted(values - set(preferred))


def _select(jobs: list[Job], **keys) -> list[Job]:
    return [j for j in jobs if all(j.get(k) == v for k, v in keys.items())]


def _epochs(jobs: list[Job]) -> str:
    """The epochs the jobs were set to run; a config value that is an interpolation (the
    job's config.yaml is stored unresolved) is replaced by the epochs the job logged."""
    e = {_epochs_of(j) for j in jobs}
    return "/".join(str(x) for x in sorted(e - {None}))
