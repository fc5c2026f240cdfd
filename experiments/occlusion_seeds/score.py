"""The eighteenth pre-registered test: aug=all_occlusion against aug=all, seeds 1 and 2.

    python experiments/occlusion_seeds/score.py [DIR]     # DIR: this folder by default

Reads, per backbone b, arm a (all, all_occlusion) and seed s, what the measurement wrote
(`python -m semkp.inference.evaluate`, `python -m semkp.robustness faults=drop_keypoint,row`,
`python -m semkp.transfer` with both arms of one seed):
    DIR/eval_{b}_{a}_s{s}/metrics.json
    DIR/faults_{b}_{a}_s{s}/robustness.json
    DIR/transfer_{b}_s{s}/raw/{b}_{a}_s{s}.npz
and prints a markdown table per backbone and the criteria of the eighteenth
(experiments/shape_decoder/preregistered_2026-12-23_occlusion.md). A seed missing any of
its files is listed as missing, and the verdict is then "incomplete" unless a seed that is
there already fails a criterion every seed must meet (2, and 3's count of worse sets).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "shape_decoder"))
from compare_transfer import REFERENCE, load, rmse  # noqa: E402
from semkp.transfer.paired import paired_difference  # noqa: E402

BACKBONES = ("pointnet2", "kpconv")
ARMS = ("all", "all_occlusion")
SEEDS = (1, 2)
FAULTS = [("drop_keypoint", "2 cameras", "occluded keypoint"), ("row", "right_lower", "row right lower"),
          ("row", "left_lower", "row left lower")]


def measures(root: Path, b: str, a: str, s: int) -> dict | None:
    """The numbers the criteria read for one run, or None when a file is missing."""
    name = f"{b}_{a}_s{s}"
    paths = (root / f"eval_{name}" / "metrics.json", root / f"faults_{name}" / "robustness.json",
             root / f"transfer_{b}_s{s}" / "raw" / f"{name}.npz")
    if not all(p.exists() for p in paths):
        return None
    out = {"test": json.loads(paths[0].read_text())["overall"]["rmse_cm"]}
    rows = {(r["fault"], r["severity"]): r for r in json.loads(paths[1].read_text())["checkpoints"][0]["rows"]}
    for f, sev, label in FAULTS:
        out[label] = rows[(f, sev)]["rmse_affected_cm"]
    errs, key = load(str(paths[2]))
    out["errors"] = {c: errs[c, "shape"] for c in key["collections"]}
    out["ood"] = float(np.mean([rmse(e) for c, e in out["errors"].items() if c != REFERENCE]))
    return out


def score(root: Path) -> None:
    verdicts = []
    for b in BACKBONES:
        runs = {(a, s): measures(root, b, a, s) for a in ARMS for s in SEEDS}
        done = [s for s in SEEDS if all(runs[a, s] is not None for a in ARMS)]
        missing = [f"{b}_{a}_s{s}" for (a, s), r in runs.items() if r is None]
        print(f"## {b}\n")
        print("| seed | arm | default test | " + " | ".join(f[2] for f in FAULTS)
              + " | mean OOD | OOD sets better / worse beyond the interval |")
        print("|---|---|---|" + "---|" * len(FAULTS) + "---|---|")
        c2, worse_ok = True, True
        for s in done:
            base, cand = runs["all", s], runs["all_occlusion", s]
            verdict = [paired_difference(base["errors"][c], cand["errors"][c])["verdict"]
                       for c in cand["errors"] if c != REFERENCE]
            n_better, n_worse = verdict.count("better"), verdict.count("worse")
            worse_ok &= n_worse <= 2
            c2 &= all(cand[f[2]] <= base[f[2]] + 0.1 for f in FAULTS)
            for a, r in (("all", base), ("all_occlusion", cand)):
                cells = [str(s), a, f"{r['test']:.2f}"] + [f"{r[f[2]]:.2f}" for f in FAULTS] + [f"{r['ood']:.3f}"]
                cells.append(f"{n_better} / {n_worse}" if a == "all_occlusion" else "-")
                print("| " + " | ".join(cells) + " |")
        print()
        if missing:
            print(f"- missing: {', '.join(missing)}")
        if len(done) < len(SEEDS):
            # criterion 2 and the per-seed worse count hold for each seed: one seed failing
            # decides them, whatever the missing seeds would show
            if done and not (c2 and worse_ok):
                print(f"- 2. or 3.: NOT met at seed(s) {done} (each seed must meet them): "
                      f"decided with {len(done)} of {len(SEEDS)} seeds\n")
                verdicts.append(False)
            else:
                print(f"- verdict: incomplete ({len(done)} of {len(SEEDS)} seeds)\n")
                verdicts.append(None)
            continue
        mean = lambda a, k: float(np.mean([runs[a, s][k] for s in SEEDS]))
        c1 = mean("all_occlusion", "test") <= mean("all", "test") + 0.05
        c3 = mean("all_occlusion", "ood") <= mean("all", "ood") and worse_ok
        print(f"- 1. mean default test {mean('all', 'test'):.3f} -> {mean('all_occlusion', 'test'):.3f} cm "
              f"(at most +0.05): {'met' if c1 else 'NOT met'}")
        print(f"- 2. each seed's occluded keypoint and lost rows at most +0.1 cm: {'met' if c2 else 'NOT met'}")
        print(f"- 3. mean OOD {mean('all', 'ood'):.3f} -> {mean('all_occlusion', 'ood'):.3f} cm (not higher), "
              f"at most 2 sets worse per seed: {'met' if c3 else 'NOT met'}\n")
        verdicts.append(c1 and c2 and c3)
    final = ("not adopted" if False in verdicts else "incomplete" if None in verdicts else "adopt")
    print(f"**The eighteenth: {final}.**")


if __name__ == "__main__":
    score(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent)
