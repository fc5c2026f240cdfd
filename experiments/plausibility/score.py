"""The thirty-fourth's verdict (preregistered_2026-12-24.md) from raw/*.npz (features.py).

    python experiments/plausibility/score.py > experiments/plausibility/score.md
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from semkp.inference.uncertainty import auroc

RAW = Path(__file__).resolve().parent / "raw"
RECIPES = {"PointNet++": ("pn2_s42", "pn2_s1", "pn2_s3"), "KPConv": ("kp_s42", "kp_s1", "kp_s3")}
CANDIDATES = ("gap", "shift", "energy+gap", "energy+shift")


def rank01(v: np.ndarray) -> np.ndarray:
    return (np.argsort(np.argsort(v, kind="stable"), kind="stable") + 0.5) / len(v)


def scores(d: dict, part: str) -> dict:
    """Each flag of one model's set, higher = flagged."""
    e, g, s = d[f"{part}_energy"], -d[f"{part}_gap"], d[f"{part}_shift"]
    return {"energy": e, "peak heat": 1.0 - d[f"{part}_peak"], "gap": g, "shift": s,
            "energy+gap": (rank01(e) + rank01(g)) / 2, "energy+shift": (rank01(e) + rank01(s)) / 2}


def pooled(models: list, part: str) -> tuple[np.ndarray, dict]:
    ds = [dict(np.load(RAW / f"{m}.npz")) for m in models]
    rmse = np.concatenate([d[f"{part}_rmse"] for d in ds])
    sc = [scores(d, part) for d in ds]
    return rmse, {k: np.concatenate([s[k] for s in sc]) for k in sc[0]}


def row(name: str, rmse: np.ndarray, sc: dict, limit: float) -> str:
    bad = rmse > limit
    cells = [f"{auroc(v, bad):.3f}" if 0 < bad.sum() < len(bad) else "-" for v in sc.values()]
    return f"| {name} | {limit:g} | {bad.sum()} of {len(bad)} | " + " | ".join(cells) + " |"


def main() -> None:
    models = [m for r in RECIPES.values() for m in r if (RAW / f"{m}.npz").exists()]
    cols = list(scores(dict(np.load(RAW / f"{models[0]}.npz")), "val"))
    head = "| set | > cm | bad scans | " + " | ".join(cols) + " |\n|" + "---|" * (3 + len(cols))
    rmse, sc = pooled(models, "val")
    limit = next((L for L in (6.0, 5.0, 4.0) if (rmse > L).sum() >= 15), None)
    print(f"# The thirty-fourth: scan flags ({len(models)} models: {', '.join(models)})\n")
    print("## Validation (the choice)\n\n" + head)
    for L in (6.0, 5.0, 4.0):
        print(row("validation, pooled", rmse, sc, L))
    if limit is None:
        print("\nNo validation limit has 15 bad scans: the test stops (not adopted).")
        return
    bad = rmse > limit
    val_auc = {k: auroc(sc[k], bad) for k in CANDIDATES}
    pick = max(CANDIDATES, key=val_auc.get)
    print(f"\nLimit {limit:g} cm. Candidate: **{pick}** (validation AUROC {val_auc[pick]:.3f} against the "
          f"energy's {auroc(sc['energy'], bad):.3f}).")
    if val_auc[pick] <= auroc(sc["energy"], bad):
        print("It does not beat the energy on validation: the test stops (not adopted).")
    print("\n## Out of distribution (the test)\n\n" + head)
    ok, why = True, []
    for recipe, ms in RECIPES.items():
        ms = [m for m in ms if m in models]
        rmse, sc = pooled(ms, "ood")
        for L in (6.0, 8.0, 10.0):
            print(row(f"{recipe} recipe, {len(ms)} seeds pooled", rmse, sc, L))
        for L in ((6.0, 8.0) if recipe == "PointNet++" else (6.0,)):
            b = rmse > L
            a_c, a_e = auroc(sc[pick], b), auroc(sc["energy"], b)
            if not a_c > a_e:
                ok = False
                why.append(f"{recipe} at {L:g} cm: {a_c:.3f} against the energy's {a_e:.3f}")
        for m in ms:
            r1, s1 = pooled([m], "ood")
            print(row(m, r1, s1, 6.0))
            b = r1 > 6.0
            if 0 < b.sum() < len(b) and auroc(s1[pick], b) < auroc(s1["energy"], b) - 0.05:
                ok = False
                why.append(f"{m} at 6 cm: {auroc(s1[pick], b):.3f} against {auroc(s1['energy'], b):.3f}")
    print(f"\n**Verdict: {'adopted' if ok and val_auc[pick] > auroc(pooled(models, 'val')[1]['energy'], bad) else 'not adopted'}**"
          + ("" if ok else " (" + "; ".join(why) + ")"))


if __name__ == "__main__":
    main()
