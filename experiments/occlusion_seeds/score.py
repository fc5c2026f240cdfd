"""The pre-registered tests of this folder, scored from what their measurements wrote.

    python experiments/occlusion_seeds/score.py [TEST] [DIR]   # TEST: eighteenth (default),
                                                             # nineteenth, twenty-second or
                                                             # twenty-seventh;
                                                             # DIR: this folder by default

The tests (experiments/shape_decoder/preregistered_2026-12-23_occlusion.md), each a recipe
arm against a candidate arm at fresh seeds:
- eighteenth: `aug=all` against `aug=all_occlusion`, both backbones, seeds 1 and 2;
- nineteenth: the same, KPConv only, seed 2;
- twenty-second: `aug=all` against `aug=all_occlusion model.shape_fit_peak=blend` (the arm
  `occblend`), KPConv only, seed 3;
- twenty-seventh: `aug=all` against `aug=all_occlusion` refitted with `fit_peak=hole` (the
  arm `occhole`), PointNet++ only, seed 3.

Reads, per backbone b, arm a and seed s (`python -m semkp.inference.evaluate`,
`python -m semkp.robustness faults=drop_keypoint,row`, `python -m semkp.transfer` with both
arms of one seed):
    DIR/eval_{b}_{a}_s{s}/metrics.json
    DIR/faults_{b}_{a}_s{s}/robustness.json
    DIR/transfer_{b}_s{s}/raw/{b}_{a}_s{s}.npz
and prints a markdown table per backbone and the three criteria, each over the seeds
that have its files:
1. the mean default test at most +0.05 cm above the recipe's (every seed's evaluate);
2. at each seed, the occluded keypoint and each lost lower row at most +0.1 cm;
3. the mean OOD RMSE not higher, and at each seed at most 2 of the 20 collections worse
   beyond their paired 95 % interval.
A criterion that some seed already fails decides the test (criterion 1 once every
seed's evaluate is there); otherwise a missing file leaves it "incomplete".
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "shape_decoder"))
from compare_transfer import REFERENCE, load, rmse  # noqa: E402
from semkp.transfer.paired import paired_difference  # noqa: E402

#: test -> (backbones, (recipe arm, candidate arm), seeds)
TESTS = {
    "eighteenth": (("pointnet2", "kpconv"), ("all", "all_occlusion"), (1, 2)),
    "nineteenth": (("kpconv",), ("all", "all_occlusion"), (2,)),
    "twenty-second": (("kpconv",), ("all", "occblend"), (3,)),
    "twenty-seventh": (("pointnet2",), ("all", "occhole"), (3,)),
}
FAULTS = [("drop_keypoint", "2 cameras", "occluded keypoint"), ("row", "right_lower", "row right lower"),
          ("row", "left_lower", "row left lower")]


def transfer_errors(npz: Path) -> tuple[dict, float]:
    """A transfer run's raw file -> ({collection: the shape decoder's errors}, the mean
    RMSE (cm) over the out-of-distribution collections, the reference left out)."""
    errs, key = load(str(npz))
    errors = {c: errs[c, "shape"] for c in key["collections"]}
    return errors, float(np.mean([rmse(e) for c, e in errors.items() if c != REFERENCE]))


def measures(root: Path, b: str, a: str, s: int) -> dict:
    """The numbers the criteria read for one run; a measurement whose file is missing is
    absent from the dict ("test", the FAULTS labels, "errors" and "ood")."""
    name = f"{b}_{a}_s{s}"
    ev, fa = root / f"eval_{name}" / "metrics.json", root / f"faults_{name}" / "robustness.json"
    tr = root / f"transfer_{b}_s{s}" / "raw" / f"{name}.npz"
    out: dict = {}
    if ev.exists():
        out["test"] = json.loads(ev.read_text())["overall"]["rmse_cm"]
    if fa.exists():
        rows = {(r["fault"], r["severity"]): r for r in json.loads(fa.read_text())["checkpoints"][0]["rows"]}
        for f, sev, label in FAULTS:
            out[label] = rows[(f, sev)]["rmse_affected_cm"]
    if tr.exists():
        out["errors"], out["ood"] = transfer_errors(tr)
    return out


def _fmt(r: dict, k: str, spec: str) -> str:
    return format(r[k], spec) if k in r else "-"


def score_backbone(root: Path, b: str, arms: tuple[str, str], seeds: tuple[int, ...]) -> bool | None:
    """Prints one backbone's table and criteria; True (adopt), False (not) or None (incomplete)."""
    base_arm, cand_arm = arms
    runs = {(a, s): measures(root, b, a, s) for a in arms for s in seeds}
    print(f"## {b}\n")
    print("| seed | arm | default test | " + " | ".join(f[2] for f in FAULTS)
          + " | mean OOD | OOD sets better / worse beyond the interval |")
    print("|---|---|---|" + "---|" * len(FAULTS) + "---|---|")
    c2, c3_count, worse = [], [], {}
    for s in seeds:
        base, cand = runs[base_arm, s], runs[cand_arm, s]
        if "errors" in base and "errors" in cand:
            verdict = [paired_difference(base["errors"][c], cand["errors"][c])["verdict"]
                       for c in cand["errors"] if c != REFERENCE]
            worse[s] = (verdict.count("better"), verdict.count("worse"))
            c3_count.append(worse[s][1] <= 2)
        if all(f[2] in base and f[2] in cand for f in FAULTS):
            c2.append(all(cand[f[2]] <= base[f[2]] + 0.1 for f in FAULTS))
        for a, r in ((base_arm, base), (cand_arm, cand)):
            cells = [str(s), a, _fmt(r, "test", ".3f")] + [_fmt(r, f[2], ".2f") for f in FAULTS]
            cells += [_fmt(r, "ood", ".3f"), f"{worse[s][0]} / {worse[s][1]}" if a == cand_arm and s in worse else "-"]
            print("| " + " | ".join(cells) + " |")
    print()
    missing = [f"{k} of {b}_{a}_s{s}" for (a, s), r in runs.items()
               for k, need in (("evaluate", "test"), ("faults", FAULTS[0][2]), ("transfer", "ood")) if need not in r]
    if missing:
        print(f"- missing: {', '.join(missing)}")

    def mean(a: str, k: str) -> float:
        return float(np.mean([runs[a, s][k] for s in seeds]))

    criteria: list[bool | None] = []
    if all("test" in runs[a, s] for a in arms for s in seeds):
        c1 = mean(cand_arm, "test") <= mean(base_arm, "test") + 0.05
        print(f"- 1. mean default test {mean(base_arm, 'test'):.3f} -> {mean(cand_arm, 'test'):.3f} cm "
              f"(at most +0.05): {'met' if c1 else 'NOT met'}")
        criteria.append(c1)
    else:
        print("- 1. default test: incomplete")
        criteria.append(None)
    # 2 and 3's count hold at each seed: one seed failing decides them
    for label, seen, n in (("2. occluded keypoint and lost rows at most +0.1 cm at each seed", c2, len(seeds)),
                           ("3. at most 2 OOD sets worse at each seed", c3_count, len(seeds))):
        state = False if False in seen else (True if len(seen) == n else None)
        print(f"- {label}: {({True: 'met', False: 'NOT met', None: f'incomplete ({len(seen)} of {n} seeds)'})[state]}")
        criteria.append(state)
    if all("ood" in runs[a, s] for a in arms for s in seeds):
        c3 = mean(cand_arm, "ood") <= mean(base_arm, "ood")
        print(f"- 3. mean OOD {mean(base_arm, 'ood'):.3f} -> {mean(cand_arm, 'ood'):.3f} cm (not higher): "
              f"{'met' if c3 else 'NOT met'}")
        criteria.append(c3)
    else:
        criteria.append(None)
    print()
    return False if False in criteria else (None if None in criteria else True)


def score(test: str, root: Path) -> str:
    if test not in TESTS:
        raise SystemExit(f"score.py: unknown test {test!r}, expected one of {', '.join(TESTS)}")
    backbones, arms, seeds = TESTS[test]
    verdicts = [score_backbone(root, b, arms, seeds) for b in backbones]
    final = "not adopted" if False in verdicts else "incomplete" if None in verdicts else "adopt"
    print(f"**The {test}: {final}.**")
    return final


if __name__ == "__main__":
    args = sys.argv[1:]
    test = args.pop(0) if args and args[0] in TESTS else "eighteenth"
    score(test, Path(args[0]) if args else Path(__file__).resolve().parent)
