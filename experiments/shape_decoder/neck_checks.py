"""The fourth pre-registration's checks (the neck at its base, generator v5).

    python experiments/shape_decoder/neck_checks.py TRANSFER_JSON NEW_LABEL OLD_LABEL

TRANSFER_JSON: a semkp.transfer report drawn around the v5 default (preset=default) with
both checkpoints: NEW_LABEL trained on v5 (make train, seed 42), OLD_LABEL the bundled
model of v4 (its neck rode with the head). Prints the neck's RMSE per posture factor by
each checkpoint's default extraction, and the three criteria.
"""
from __future__ import annotations

import json
import sys


def main(argv) -> int:
    d = json.load(open(argv[0]))
    new, old = argv[1], argv[2]
    method = lambda label: "shape" if "shape" in d["scores"][label]["in_distribution"] else "refined"
    neck = lambda label, f: d["scores"][label][f][method(label)]["per_keypoint_cm"]["neck"]
    rmse = lambda label, f: d["scores"][label][f][method(label)]["rmse_cm"]
    print("| factor | neck cm, " + new + " | neck cm, " + old + " | RMSE cm, " + new + " | RMSE cm, " + old + " |")
    print("|---|---|---|---|---|")
    for f in ("in_distribution", "head_raised", "head_lowered", "randomized"):
        print(f"| {f} | {neck(new, f):.2f} | {neck(old, f):.2f} | {rmse(new, f):.2f} | {rmse(old, f):.2f} |")
    ref = neck(new, "in_distribution")
    c1 = max(neck(new, "head_raised"), neck(new, "head_lowered")) <= 1.3 * ref
    ratios = {f: rmse(new, f) / rmse(new, "in_distribution") for f in d["scores"][new] if f != "in_distribution"}
    worst = max(ratios, key=ratios.get)
    c2 = ratios[worst] <= 1.3 and rmse(new, "in_distribution") <= 5.31
    c3 = neck(old, "head_raised") >= 1.5 * neck(new, "head_raised")
    print(f"\n1. neck on head_raised / head_lowered <= 1.3 x in-distribution ({ref:.2f} cm): "
          f"{neck(new, 'head_raised'):.2f} / {neck(new, 'head_lowered'):.2f}: {'met' if c1 else 'NOT met'}")
    print(f"2. largest ratio {ratios[worst]:.3f} ({worst}) <= 1.3 and in-distribution "
          f"{rmse(new, 'in_distribution'):.2f} <= 5.31 cm: {'met' if c2 else 'NOT met'}")
    print(f"3. the v4 model's neck on head_raised {neck(old, 'head_raised'):.2f} >= 1.5 x the new model's: "
          f"{'met' if c3 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
