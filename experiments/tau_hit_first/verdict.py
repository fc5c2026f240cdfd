"""The thirty-eighth (preregistered_2026-12-24.md), scored from what its measurements wrote.

    python experiments/tau_hit_first/verdict.py [DIR]      # DIR: this folder

The thirty-fifth's scorer (tau_after_fit/verdict.py: the same three criteria and the
same files) on four fresh models b and two arms a (base: the decoder as shipped; tau: tau
chosen after the heat fit, a hit keypoint keeping the first tau's variance):
    DIR/eval_{b}_{a}/per_scan.csv          python -m semkp.inference.evaluate
    DIR/faults_{b}_{a}/robustness.json     python -m semkp.robustness faults=drop_keypoint,row,drop_random
    DIR/transfer/raw/{b}_{a}.npz           python -m semkp.transfer (the eight arms in one run)
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("tau_after_fit_verdict", HERE.parent / "tau_after_fit" / "verdict.py")
t35 = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(t35)

MODELS = {"kp1": "KPConv recipe, seed 1", "kp3": "KPConv recipe, seed 3",
          "pn1": "PointNet++ (make train), seed 1", "pn3": "PointNet++ (make train), seed 3"}


if __name__ == "__main__":
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE
    verdicts = [t35.score_model(root, b, title) for b, title in MODELS.items()]
    print(f"**The thirty-eighth: {'adopted' if all(verdicts) else 'not adopted'}.**")
