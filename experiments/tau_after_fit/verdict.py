"""The thirty-fifth (preregistered_2026-12-24.md), scored from what its measurements wrote.

    python experiments/tau_after_fit/verdict.py [DIR]      # DIR: this folder

Reads, per model b (pn2: the bundled PointNet++; kp: KPConv's recipe at seed 42) and arm
a (base: the decoder as it is; tau: refitted with tau chosen again after the heat fit):
    DIR/eval_{b}_{a}/per_scan.csv          python -m semkp.inference.evaluate
    DIR/faults_{b}_{a}/robustness.json     python -m semkp.robustness faults=drop_keypoint,row,drop_random
    DIR/transfer/raw/{b}_{a}.npz           python -m semkp.transfer (the four arms in one run)
and prints per model a table and the three criteria.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

def _load(name: str, path: Path):
    """The thirty-third's scorer (missing_cameras/score.py) under its own name: it imports
    occlusion_seeds' `score` itself."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


_t33 = _load("missing_cameras_score", HERE.parent / "missing_cameras" / "score.py")
OCCLUDED, RANDOM, ROWS = _t33.OCCLUDED, _t33.RANDOM, _t33.ROWS
fault_rows, fault_cell = _t33.fault_rows, _t33.fault_cell
test_errors, transfer_errors = _t33.test_errors, _t33.transfer_errors
REFERENCE, rmse, paired_difference = _t33.REFERENCE, _t33.rmse, _t33.paired_difference

MODELS = {"pn2": "bundled PointNet++ (seed 42)", "kp": "KPConv recipe (seed 42)"}


def score_model(root: Path, b: str, title: str) -> bool:
    arms = {}
    for a in ("base", "tau"):
        arms[a] = {"test": test_errors(root / f"eval_{b}_{a}" / "per_scan.csv"),
                   "faults": fault_rows(root / f"faults_{b}_{a}" / "robustness.json"),
                   "ood": transfer_errors(root / "transfer" / "raw" / f"{b}_{a}.npz")[0]}
    base, cand = arms["base"], arms["tau"]
    print(f"## {title}\n")
    t = paired_difference(base["test"], cand["test"])
    c1 = t["high_cm"] <= 0.02
    print(f"- 1. default test {rmse(base['test']):.3f} -> {rmse(cand['test']):.3f} cm "
          f"({t['diff_cm']:+.3f} [{t['low_cm']:+.3f}, {t['high_cm']:+.3f}]; upper end at most +0.02): "
          f"{'met' if c1 else 'NOT met'}")
    sets = [c for c in cand["ood"] if c != REFERENCE]
    strict = {c: paired_difference(base["ood"][c], cand["ood"][c], level=1 - 0.05 / len(sets)) for c in sets}
    loose = {c: paired_difference(base["ood"][c], cand["ood"][c]) for c in sets}
    worse = [c for c, v in strict.items() if v["verdict"] == "worse"]
    better = [c for c, v in loose.items() if v["verdict"] == "better"]
    worse95 = [c for c, v in loose.items() if v["verdict"] == "worse"]
    pooled = paired_difference(np.concatenate([base["ood"][c] for c in sets]),
                               np.concatenate([cand["ood"][c] for c in sets]))
    c2 = pooled["diff_cm"] <= 0.01 and not worse
    mean = lambda arm: float(np.mean([rmse(arm["ood"][c]) for c in sets]))
    print(f"- 2. {len(sets)} OOD collections: mean RMSE {mean(base):.3f} -> {mean(cand):.3f} cm; all "
          f"{sum(len(cand['ood'][c]) for c in sets)} scans pooled {pooled['diff_cm']:+.3f} "
          f"[{pooled['low_cm']:+.3f}, {pooled['high_cm']:+.3f}]; better / worse beyond the 95 % interval "
          f"{len(better)} / {len(worse95)}{' (' + ', '.join(worse95) + ')' if worse95 else ''}; worse beyond "
          f"the Bonferroni interval {len(worse)}{' (' + ', '.join(worse) + ')' if worse else ''}: "
          f"{'met' if c2 else 'NOT met'}")
    print("\n| fault | base: affected RMSE (x clean) | tau after the fit | difference | bound |\n|---|---|---|---|---|")
    c3 = True
    for key in [OCCLUDED] + ROWS + RANDOM:
        a, z = base["faults"][key], cand["faults"][key]
        delta = z["rmse_affected_cm"] - a["rmse_affected_cm"]
        bound = 0.05 if key == OCCLUDED else 0.3 if key in ROWS else 0.1
        ok = delta <= bound
        c3 &= ok
        print(f"| {key[0]} {key[1]} | {fault_cell(a)} | {fault_cell(z)} | {delta:+.2f}{'' if ok else ' (fails)'} "
              f"| +{bound:g} |")
    print(f"\n- 3. faults within their bounds: {'met' if c3 else 'NOT met'}")
    r = cand["faults"][OCCLUDED]
    print(f"- issue 27's ratio: x{base['faults'][OCCLUDED]['ratio_affected']:.3f} -> x{r['ratio_affected']:.3f} "
          f"[{r['ratio_affected_low']:.3f}, {r['ratio_affected_high']:.3f}] "
          f"({'<=' if r['ratio_affected'] <= 1.5 else '>'} 1.5; reported, not a criterion)\n")
    return c1 and c2 and c3


if __name__ == "__main__":
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE
    verdicts = [score_model(root, b, title) for b, title in MODELS.items()]
    print(f"**The thirty-fifth: {'adopted' if all(verdicts) else 'not adopted'}.**")
