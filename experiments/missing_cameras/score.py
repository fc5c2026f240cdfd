"""The thirty-second and thirty-third pre-registered tests (experiments/shape_decoder/
preregistered_2026-12-23_occlusion.md), scored from what their measurements wrote.

    python experiments/missing_cameras/score.py [thirty-second|thirty-third] [DIR]
                                               # DIR: this folder (thirty-second), t33/ (thirty-third)

Reads, per model b (thirty-second: pn2, the bundled PointNet++, and kp, KPConv's recipe at
seed 42; thirty-third: pn2_s1, pn2_s3, pn2_s4, PointNet++'s recipe at those seeds, and
kp_s1, KPConv's recipe at seed 1) and arm a (on: the missing-camera reading; off: the
same checkpoint with missing_cameras=false):
    DIR/eval_{b}_{a}/per_scan.csv          python -m semkp.inference.evaluate
    DIR/faults_{b}_{a}/robustness.json     python -m semkp.robustness faults=drop_keypoint,row,drop_random
    DIR/transfer_{a}/raw/{b}_{a}.npz       python -m semkp.transfer (both models, one run per arm)
and prints per model a markdown table and the three criteria:
1. the default test at most +0.02 cm above the baseline (off);
2. thirty-second: the mean OOD RMSE at most +0.005 cm above it and no collection worse
   beyond its paired 95 % interval; thirty-third: all OOD scans pooled at most +0.01 cm
   and no collection worse beyond its Bonferroni interval (24 sets);
3. each lost lower row lower, drop_random at most +0.1 cm at each severity, and the
   occluded keypoint lower (thirty-third: for KPConv at most +0.02 cm).
Issue 27's ratio (the occluded keypoint over its clean error) is printed beside them.
"""
from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "occlusion_seeds"))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "shape_decoder"))
from compare_transfer import REFERENCE, rmse  # noqa: E402
from score import transfer_errors  # noqa: E402
from semkp.transfer.paired import paired_difference  # noqa: E402

TESTS = {
    "thirty-second": {"pn2": "bundled PointNet++ (seed 42)", "kp": "KPConv recipe (seed 42)"},
    "thirty-third": {"pn2_s1": "PointNet++ recipe, seed 1", "pn2_s3": "PointNet++ recipe, seed 3",
                     "pn2_s4": "PointNet++ recipe, seed 4", "kp_s1": "KPConv recipe, seed 1"},
}
OCCLUDED = ("drop_keypoint", "2 cameras")
ROWS = [("row", "right_lower"), ("row", "left_lower")]
RANDOM = [("drop_random", f"{k} camera{'s' if k > 1 else ''}") for k in (1, 2, 4)]


def test_errors(path: Path) -> np.ndarray:
    """evaluate's per_scan.csv -> (scans, m) shape-decoder errors (cm), scans by name."""
    rows = sorted(csv.DictReader(open(path)), key=lambda r: r["scan"])
    cols = [c for c in rows[0] if c.startswith("shape_err_cm_")]
    return np.array([[float(r[c]) for c in cols] for r in rows])


def fault_rows(path: Path) -> dict:
    return {(r["fault"], r["severity"]): r for r in json.loads(path.read_text())["checkpoints"][0]["rows"]}


def fault_cell(r: dict) -> str:
    """A robustness row -> "RMSE (xRATIO [LOW, HIGH])" of its affected keypoints."""
    return (f"{r['rmse_affected_cm']:.2f} (x{r['ratio_affected']:.2f} "
            f"[{r['ratio_affected_low']:.2f}, {r['ratio_affected_high']:.2f}])")


def score_model(root: Path, b: str, title: str, test: str) -> bool:
    on, off = {}, {}
    for arm, d in (("on", on), ("off", off)):
        d["test"] = test_errors(root / f"eval_{b}_{arm}" / "per_scan.csv")
        d["faults"] = fault_rows(root / f"faults_{b}_{arm}" / "robustness.json")
        d["ood"], _ = transfer_errors(root / f"transfer_{arm}" / "raw" / f"{b}_{arm}.npz")
    print(f"## {title}\n")
    t = paired_difference(off["test"], on["test"])
    changed = int((np.abs(on["test"] - off["test"]).max(1) > 1e-9).sum())
    c1 = t["diff_cm"] <= 0.02
    print(f"- 1. default test {rmse(off['test']):.3f} -> {rmse(on['test']):.3f} cm "
          f"({t['diff_cm']:+.3f} [{t['low_cm']:+.3f}, {t['high_cm']:+.3f}]; {changed} of "
          f"{len(on['test'])} scans changed): {'met' if c1 else 'NOT met'}")
    sets = [c for c in on["ood"] if c != REFERENCE]
    verdicts = {c: paired_difference(off["ood"][c], on["ood"][c]) for c in sets}
    mean_off = float(np.mean([rmse(off["ood"][c]) for c in sets]))
    mean_on = float(np.mean([rmse(on["ood"][c]) for c in sets]))
    worse = [c for c, v in verdicts.items() if v["verdict"] == "worse"]
    better = [c for c, v in verdicts.items() if v["verdict"] == "better"]
    moved = [c for c in sets if np.abs(on["ood"][c] - off["ood"][c]).max() > 1e-9]
    strict = {c: paired_difference(off["ood"][c], on["ood"][c], level=1 - 0.05 / len(sets)) for c in sets}
    worse_strict = [c for c, v in strict.items() if v["verdict"] == "worse"]
    pooled = paired_difference(np.concatenate([off["ood"][c] for c in sets]),
                               np.concatenate([on["ood"][c] for c in sets]))
    if test == "thirty-second":
        c2 = mean_on <= mean_off + 0.005 and not worse
    else:
        c2 = pooled["diff_cm"] <= 0.01 and not worse_strict
    print(f"- 2. mean OOD RMSE over {len(sets)} collections {mean_off:.4f} -> {mean_on:.4f} cm; "
          f"better / worse beyond the interval {len(better)} / {len(worse)}"
          f"{' (' + ', '.join(worse) + ')' if worse else ''}; worse beyond the Bonferroni interval "
          f"{len(worse_strict)}{' (' + ', '.join(worse_strict) + ')' if worse_strict else ''}; all "
          f"{sum(len(on['ood'][c]) for c in sets)} OOD scans pooled {pooled['diff_cm']:+.4f} "
          f"[{pooled['low_cm']:+.4f}, {pooled['high_cm']:+.4f}]; collections with any keypoint moved: "
          f"{len(moved)}: {'met' if c2 else 'NOT met'}")
    print("\n| fault | off: affected RMSE (x clean) | on | on - off |\n|---|---|---|---|")
    c3 = True
    for key in [OCCLUDED] + ROWS + RANDOM:
        a, z = off["faults"][key], on["faults"][key]
        delta = z["rmse_affected_cm"] - a["rmse_affected_cm"]
        if key in ROWS or (key == OCCLUDED and (test == "thirty-second" or b.startswith("pn2"))):
            ok = delta < 0
        else:
            ok = delta <= (0.02 if key == OCCLUDED else 0.1)
        c3 &= ok
        print(f"| {key[0]} {key[1]} | {fault_cell(a)} | {fault_cell(z)} | {delta:+.2f}{'' if ok else ' (fails)'} |")
    print(f"\n- 3. the lost rows and the occluded keypoint lower (thirty-third, KPConv: the occluded "
          f"keypoint at most +0.02), drop_random at most +0.1: {'met' if c3 else 'NOT met'}")
    r = on["faults"][OCCLUDED]
    print(f"- issue 27's ratio with the reading: x{r['ratio_affected']:.3f} "
          f"[{r['ratio_affected_low']:.3f}, {r['ratio_affected_high']:.3f}] "
          f"({'<=' if r['ratio_affected'] <= 1.5 else '>'} 1.5)\n")
    return c1 and c2 and c3


if __name__ == "__main__":
    args = sys.argv[1:]
    test = args.pop(0) if args and args[0] in TESTS else "thirty-second"
    here = Path(__file__).resolve().parent
    root = Path(args[0]) if args else (here if test == "thirty-second" else here / "t33")
    verdicts = [score_model(root, b, title, test) for b, title in TESTS[test].items()]
    print(f"**The {test}: {'adopt' if all(verdicts) else 'not adopted'}.**")
