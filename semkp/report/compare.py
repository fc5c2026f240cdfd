"""Differences between two cells of a sweep, measured against the spread of the seeds.

The paper's claims are differences (augmentation against none, 150 epochs against 50,
50 scans against 200). A difference means something only when it is larger than what
another seed would change, so each comparison gives the two means, their difference,
Welch's t-test over the seeds of each cell (no assumption that both cells spread
alike) and whether the seeds' ranges overlap. "Exceeds the seed spread" is Welch's
two-sided p < 0.05; with one seed in a cell there is no spread to compare with and the
verdict is "one seed".
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semkp.report.cells import _order, _select, _stat, cell_values
from semkp.report.jobs import BACKBONE_NAMES, CELL_KEY, Job, backbone_label

#: Welch's two-sided p below which a difference exceeds the seed spread.
ALPHA = 0.05


@dataclass(frozen=True)
class Difference:
    """b - a over the seeds of two cells (values in the metric's unit, already scaled)."""
    a: tuple[float, ...]
    b: tuple[float, ...]

    @property
    def delta(self) -> float:
        return float(np.mean(self.b) - np.mean(self.a))

    @property
    def p(self) -> float | None:
        """Welch's two-sided p; None with fewer than 2 seeds in a cell, 0.0 when both cells
        have no spread at all and differ (nan when they are equal)."""
        if len(self.a) < 2 or len(self.b) < 2:
            return None
        from scipy.stats import ttest_ind
        va, vb = np.var(self.a, ddof=1), np.var(self.b, ddof=1)
        if va == 0 and vb == 0:
            return 0.0 if self.delta != 0 else float("nan")
        return float(ttest_ind(self.b, self.a, equal_var=False).pvalue)

    @property
    def ranges_overlap(self) -> bool:
        return min(self.b) <= max(self.a) and min(self.a) <= max(self.b)

    @property
    def verdict(self) -> str:
        p = self.p
        if p is None:
            return "one seed"
        return "exceeds the seed spread" if p < ALPHA else "within the seed spread"


def difference(a: list[float], b: list[float]) -> Difference | None:
    """The Difference b - a, or None when a cell has no value."""
    if not a or not b:
        return None
    return Difference(tuple(float(x) for x in a), tuple(float(x) for x in b))


#: (label, cell a, cell b): the comparisons each sweep's claims rest on; a cell is the
#: choices that select its jobs. b - a is reported.
TABLE_I_PAIRS = [
    ("augmentation, short schedule (all_50 - none_50)", {CELL_KEY: "none_50"}, {CELL_KEY: "all_50"}),
    ("augmentation, long schedule (all_150 - none_150)", {CELL_KEY: "none_150"}, {CELL_KEY: "all_150"}),
    ("long schedule, augmented (all_150 - all_50)", {CELL_KEY: "all_50"}, {CELL_KEY: "all_150"}),
    ("long schedule, not augmented (none_150 - none_50)", {CELL_KEY: "none_50"}, {CELL_KEY: "none_150"}),
]
SAMPLING_PAIRS = [
    (f"augmentation at {n} scans (all - none)", {"split": s, "aug": "none"}, {"split": s, "aug": "all"})
    for s, n in (("n200", 200), ("n100", 100), ("n50", 50))
] + [
    (f"50 instead of 200 scans, {a}", {"split": "n200", "aug": a}, {"split": "n50", "aug": a})
    for a in ("none", "all")
]


def ablation_pairs(augs: list[str]) -> list[tuple[str, dict, dict]]:
    """Each augmentation against none."""
    return [(f"{a} - none", {"aug": "none"}, {"aug": a}) for a in augs if a != "none"]


def table_differences(jobs: list[Job], pairs: list[tuple[str, dict, dict]], key: str,
                      scale: float = 1.0, unit: str = "", digits: int = 2) -> str:
    """A markdown table of each pair's b - a per backbone, with Welch's p and the verdict;
    "" when no pair has both cells."""
    backbones = _order({j.get("backbone") for j in jobs} - {None}, list(BACKBONE_NAMES))
    values = lambda cell: [v * scale for v in cell_values(_select(jobs, backbone=b, **cell), key)]
    rows = []
    for b in backbones:
        for label, ca, cb in pairs:
            d = difference(values(ca), values(cb))
            if d is None:
                continue
            p = d.p
            rows.append(f"| {backbone_label(b)} | {label} | {_stat(list(d.a), digits=digits)} | "
                        f"{_stat(list(d.b), digits=digits)} | {d.delta:+.{digits}f} | "
                        f"{'' if p is None else f'{p:.3f}'} | {'no' if not d.ranges_overlap else 'yes'} | "
                        f"{d.verdict} |")
    if not rows:
        return ""
    return (f"**Differences against the seed spread** (`{key}`{', ' + unit if unit else ''}; b - a; "
            f"Welch's t-test over the seeds, two-sided; exceeds the spread when p < {ALPHA}):\n\n"
            "| backbone | comparison | a | b | b - a | p | seed ranges overlap | verdict |\n"
            "|---|---|---|---|---|---|---|---|\n" + "\n".join(rows))
