"""The walk default's pre-registered 3-seed adoption rule (preregistered_2026-12-22.md, third).

    python experiments/shape_decoder/walk_rule.py RAW_DIR default=L1,L2,L3 walk=L4,L5,L6 \
        default_cands=A.pkl,B.pkl,C.pkl walk_cands=D.pkl,E.pkl,F.pkl

RAW_DIR: a semkp.transfer report's raw/ folder holding the six labels' scores (the same
collections for all); *_cands: headroom.py's candidate caches of the same checkpoints, in
the same order (for the stretched legs of stretched_legs.py, 12 cm, 1.1 x, at each
checkpoint's own weight). Adopt when (a) the mean over seeds of the mean shape RMSE over
the 20 out-of-distribution sets is not higher, (b) the mean largest ratio is not higher
and no walk seed's exceeds 1.3, (c) all four legs come back on more scans of
in_distribution and randomized than with the default's models.
"""
from __future__ import annotations

import pickle
import sys

import numpy as np

from semkp.shape.decode import search
from stretched_legs import FRONT, REAR, with_lookalikes

STRETCH_COLLECTIONS = ("in_distribution", "randomized")


def transfer_numbers(raw: str, label: str) -> dict:
    z = np.load(f"{raw}/{label}.npz")
    facs = [k.split("__")[0] for k in z.files if k.endswith("__errors__shape")]
    r = {f: float(np.sqrt(np.mean(z[f"{f}__errors__shape"] ** 2))) for f in facs}
    ood = [f for f in facs if f != "in_distribution"]
    worst = max(ood, key=lambda f: r[f])
    return {"in_dist": r["in_distribution"], "mean_ood": float(np.mean([r[f] for f in ood])),
            "largest": r[worst] / r["in_distribution"], "worst": worst, "n_ood": len(ood)}


def legs_back(cache: str) -> tuple[int, int]:
    """(scans with all four leg tops back within 5 cm of their first mode, scans)."""
    d = pickle.loads(open(cache, "rb").read())
    model, s = d["model"], d["settings"]
    back = total = 0
    for name in STRETCH_COLLECTIONS:
        for c, _ in d["scans"][name]:
            first = np.stack([p[0] for p in c.positions])
            X = search(with_lookalikes(c, 0.12, 1.1), model, s).keypoints
            legs = FRONT + REAR
            back += int(np.all(np.linalg.norm(X[legs] - first[legs], axis=-1) < 0.05))
            total += 1
    return back, total


def main(argv) -> int:
    raw = argv[0]
    opts = dict(a.split("=", 1) for a in argv[1:])
    groups = {}
    print("| group | label | in-dist shape cm | mean OOD shape cm | largest ratio (set) | stretched legs back |")
    print("|---|---|---|---|---|---|")
    for g in ("default", "walk"):
        labels = opts[g].split(",")
        caches = opts.get(f"{g}_cands", "").split(",") if opts.get(f"{g}_cands") else [None] * len(labels)
        rows = []
        for label, cache in zip(labels, caches):
            t = transfer_numbers(raw, label)
            b = legs_back(cache) if cache else None
            rows.append((t, b))
            bt = f"{b[0]} of {b[1]}" if b else "-"
            print(f"| {g} | {label} | {t['in_dist']:.2f} | {t['mean_ood']:.3f} | {t['largest']:.3f} ({t['worst']}) | {bt} |")
        groups[g] = rows
    mean = lambda g, k: float(np.mean([t[k] for t, _ in groups[g]]))
    back = lambda g: sum(b[0] for _, b in groups[g] if b) if all(b for _, b in groups[g]) else None
    a = mean("walk", "mean_ood") <= mean("default", "mean_ood")
    b = mean("walk", "largest") <= mean("default", "largest") and max(t["largest"] for t, _ in groups["walk"]) <= 1.3
    print(f"\n(a) mean of mean OOD shape RMSE: default {mean('default', 'mean_ood'):.3f}, walk {mean('walk', 'mean_ood'):.3f} cm: {'pass' if a else 'FAIL'}")
    print(f"(b) mean largest ratio: default {mean('default', 'largest'):.3f}, walk {mean('walk', 'largest'):.3f}; "
          f"walk's largest {max(t['largest'] for t, _ in groups['walk']):.3f}: {'pass' if b else 'FAIL'}")
    if back("default") is not None and back("walk") is not None:
        c = back("walk") > back("default")
        print(f"(c) stretched legs back ({' + '.join(STRETCH_COLLECTIONS)}, three models): default {back('default')}, "
              f"walk {back('walk')}: {'pass' if c else 'FAIL'}")
    else:
        c = None
        print("(c) not scored (no candidate caches)")
    print(f"adopt: {'yes' if a and b and c else 'no'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
