"""Exploration: issue 27's scan flag (RMSE > 10 cm) pooled over today's models.

    python experiments/shape_decoder/union_flags_pooled.py

One checkpoint's 480 out-of-distribution scans hold 0-5 scans beyond 10 cm, too few for an
AUROC. This pools the transfer runs of every model decoded with the decoder adopted since
the thirteenth (heat fit, mirror heats): each (model, decoder) pair's 20 OOD collections x
24 scans, the scans of one collection shared between the models (so the pooled scans
are not independent draws). Per pair and pooled: scans beyond 10, 8 and 6 cm, and the AUROC
of the plausibility (the decoded configuration's energy) and of the lowest peak heat as
their flag: the transfer report's own `union_flags` (semkp.transfer.run), read from
the run files by its `_load_raw`.

A second table adds the four collections of 2026-12-24 (stride_long and the three
compound ones, `transfer/v5_compound/`) for the six models scored on them: 24 OOD
collections, 576 scans each.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from semkp.transfer.collections import REFERENCE, pick
from semkp.transfer.run import _load_raw, union_flags

HERE = Path(__file__).resolve().parent
EXP = HERE.parent
#: cm: issue 27's 10, and lower limits where 10 holds no scan
LIMITS = (10.0, 8.0, 6.0)
#: (run file, the pair's name): every model with the adopted decoder of its recipe
RUNS = [
    ("transfer/v5_mirror_heat_fit_thirteenth/raw/pointnet2_make_train_v5_s42.npz", "PointNet++ s42 (bundled)"),
    ("transfer/v5_mirror_heat_fit_thirteenth/raw/kpconv_make_train_v5_s42.npz", "KPConv aug=all s42"),
    ("occlusion_seeds/transfer_pointnet2_s1/raw/pointnet2_all_s1.npz", "PointNet++ s1"),
    ("occlusion_seeds/transfer_pointnet2_s3/raw/pointnet2_all_s3.npz", "PointNet++ s3"),
    ("occlusion_seeds/transfer_kpconv_s1/raw/kpconv_all_s1.npz", "KPConv aug=all s1"),
    ("occlusion_seeds/transfer_kpconv_s3/raw/kpconv_all_s3.npz", "KPConv aug=all s3"),
    ("transfer/v5_occlusion_blend/raw/kpconv_all_occlusion_s42.npz", "KPConv recipe s42"),
    ("transfer/v5_occlusion_blend/raw/kpconv_all_occlusion_s1.npz", "KPConv recipe s1"),
    ("occlusion_seeds/transfer_kpconv_s3/raw/kpconv_occblend_s3.npz", "KPConv recipe s3"),
]


#: the same models' runs on the collections added on 2026-12-24 (their file, by name)
COMPOUND = {name: f"transfer/v5_compound/raw/{label}.npz" for name, label in [
    ("PointNet++ s42 (bundled)", "pointnet2_make_train_v5_s42"), ("PointNet++ s1", "pointnet2_all_s1"),
    ("PointNet++ s3", "pointnet2_all_s3"), ("KPConv recipe s42", "kpconv_all_occlusion_s42"),
    ("KPConv recipe s1", "kpconv_all_occlusion_s1"), ("KPConv recipe s3", "kpconv_occblend_s3")]}


def factors_of(path: Path) -> list:
    """The collections a run file was scored on (its key), as transfer Factors."""
    key = json.loads(str(np.load(path)["__key__"]))
    return pick(",".join(c for c in key["collections"] if c != REFERENCE))


def merged(raws: list[dict]) -> dict:
    """Several runs' raw scores on the same collections as one run's: each collection's
    arrays concatenated over the runs (the scans of every model, one after another)."""
    out = {}
    for c in raws[0]:
        out[c] = {"errors": {m: np.concatenate([r[c]["errors"][m] for r in raws]) for m in raws[0][c]["errors"]}}
        for k in ("confidence", "plausibility", "shape_d2"):
            out[c][k] = np.concatenate([r[c][k] for r in raws])
    return out


def line(name: str, raw: dict, factors: list) -> str:
    cells = [name]
    for limit in LIMITS:
        f = union_flags({name: raw}, factors, limit_cm=limit)[name]
        cells += ([str(f["n_scans"])] if limit == LIMITS[0] else []) + [str(f["n_bad"])]
        cells.append(f"{f['auroc_plausibility']:.3f} / {f['auroc_peak_heat']:.3f}" if f["n_bad"] else "-")
    return "| " + " | ".join(cells) + " |"


def header(first: str = "model (decoder of its recipe)") -> None:
    """The two header lines of a table of `line`s."""
    print(f"| {first} | OOD scans | "
          + " | ".join(f"> {g:g} cm | AUROC plausibility / peak heat" for g in LIMITS) + " |")
    print("|---|---|" + "---|---|" * len(LIMITS))


def table(runs: list[tuple[str, list[str]]]) -> None:
    """One table: per model its run files' collections together, then all models pooled."""
    header()
    raws, factors = [], None
    for name, rels in runs:
        missing = [r for r in rels if not (EXP / r).is_file()]
        if missing:
            print(f"| {name} | missing: {missing[0]} |")
            continue
        fs = [factors_of(EXP / r) for r in rels]
        merged_f = [fs[0][0]] + [f for part in fs for f in part if f.name != REFERENCE]
        factors = factors or merged_f
        if [f.name for f in merged_f] != [f.name for f in factors]:
            raise SystemExit(f"{name}: other collections than the first model's")
        raw = {}
        for r, part in zip(rels, fs):
            got = _load_raw(EXP / r, part, None)
            if got is None:
                raise SystemExit(f"{r}: unkeyed, or lacks a collection of its own key")
            raw.update(got)
        raws.append(raw)
        print(line(name, raw, factors))
    print(line(f"**pooled ({len(raws)} models)**", merged(raws), factors))


def main() -> None:
    table([(name, [rel]) for rel, name in RUNS])
    print()
    table([(name, [rel, COMPOUND[name]]) for rel, name in RUNS if name in COMPOUND])


if __name__ == "__main__":
    main()
