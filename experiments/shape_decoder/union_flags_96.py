"""The twenty-ninth (preregistered_2026-12-23_occlusion.md): issue 27's scan flag on the union
of the out-of-distribution collections, with stride_long and compound_all at 96 scans.

    python experiments/shape_decoder/union_flags_96.py

Per model: its 20 earlier OOD collections (its run file of union_flags_pooled.py), the two
compound collections that fail rarely (compound_herd_rig, compound_posture: v5_compound/)
and stride_long and compound_all from v5_compound_96/, in place of their 24-scan versions
when those are the 96-scan collections' first 24 scans (checked: equal errors), else
beside them. Per recipe, its three seeds pooled: the scans beyond 10 (8, 6) cm and the AUROC
of the plausibility and of the lowest peak heat as their flag (semkp.transfer.run's
union_flags over the merged runs).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from semkp.transfer.collections import BY_NAME, REFERENCE, Factor
from semkp.transfer.run import _load_raw

import union_flags_pooled as ufp

EXP = Path(__file__).resolve().parent.parent
RECIPES = {"PointNet++ recipe": ("PointNet++ s42 (bundled)", "PointNet++ s1", "PointNet++ s3"),
           "KPConv recipe": ("KPConv recipe s42", "KPConv recipe s1", "KPConv recipe s3")}
FAILING = ("stride_long", "compound_all")


def model_raw(name: str) -> tuple[dict, list, bool]:
    """One model's OOD scores as one run's raw dict and its factors; and whether the 24-scan
    failing collections were replaced (the first 24 of 96 are the same scans)."""
    rel = dict((n, r) for r, n in ufp.RUNS)[name]
    old_f = ufp.factors_of(EXP / rel)
    raw = _load_raw(EXP / rel, old_f, None)
    comp_path = EXP / ufp.COMPOUND[name]
    comp_f = ufp.factors_of(comp_path)
    comp = _load_raw(comp_path, comp_f, None)
    label = Path(ufp.COMPOUND[name]).stem
    p96 = EXP / "transfer" / "v5_compound_96" / "raw" / f"{label}.npz"
    f96 = ufp.factors_of(p96)
    r96 = _load_raw(p96, f96, None)
    same = all(np.array_equal(r96[c]["errors"]["shape"][:24], comp[c]["errors"]["shape"]) for c in FAILING)
    for c, v in comp.items():
        if c == REFERENCE or (same and c in FAILING):
            continue
        raw[c if c not in FAILING else c + "_24"] = v
    for c in FAILING:
        raw[c] = r96[c]
    # union_flags reads each factor's name only: a 24-scan collection kept beside its
    # 96-scan version gets a stand-in Factor under its own key
    names = [f.name for f in old_f] + [c for c in raw if c not in {f.name for f in old_f}]
    factors = [BY_NAME.get(n) or Factor(n, "compound", "", lambda g: None) for n in names]
    return raw, factors, same


def main() -> None:
    ufp.header("model")
    for recipe, models in RECIPES.items():
        raws, factors = [], None
        for m in models:
            raw, fs, same = model_raw(m)
            factors = factors or fs
            assert [f.name for f in fs] == [f.name for f in factors]
            raws.append(raw)
            print(ufp.line(m + ("" if same else " (24-scan versions kept beside)"), raw, fs))
        print(ufp.line(f"**{recipe}, 3 seeds pooled**", ufp.merged(raws), factors))


if __name__ == "__main__":
    main()
