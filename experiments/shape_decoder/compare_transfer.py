"""Two decoders of one network on the transfer collections, paired scan by scan.

    python experiments/shape_decoder/compare_transfer.py BASE.npz CAND.npz [NAME=OTHER.npz ...]

BASE.npz and CAND.npz are `python -m semkp.transfer` raw files (OUT/raw/LABEL.npz) of
the same network scored on the same collections (their keys' collection digests must
agree), e.g. the stored decoder against a refitted copy. Their `shape` errors are
compared per collection: RMSE, the paired difference CAND - BASE and its 95 % interval
(semkp.transfer.paired), the ratio to in_distribution, the share of keypoints > 10 cm
off; then the criteria of the pre-registrations (mean OOD RMSE, sets worse beyond the
interval, largest ratio) and issue 27's (sets better than `refined`, the far share
halved where refined has >= 5 %). NAME=OTHER.npz adds another decoder's shape RMSE as
a column. Prints a markdown table.
"""
from __future__ import annotations

import json
import sys

import numpy as np

from semkp.transfer.paired import paired_difference

REFERENCE = "in_distribution"
FAR_CM = 10.0


def load(path: str) -> tuple[dict, dict]:
    """(errors per (collection, extraction) (S, m) cm, the raw file's key)."""
    z = np.load(path, allow_pickle=False)
    key = json.loads(str(z["__key__"]))
    errs = {}
    for k in z.files:
        parts = k.split("__")
        if len(parts) == 3 and parts[1] == "errors":
            errs[parts[0], parts[2]] = np.asarray(z[k], np.float64)
    return errs, key


def rmse(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e ** 2)))


def main(base_path: str, cand_path: str, others: dict[str, str]) -> None:
    base, bkey = load(base_path)
    cand, ckey = load(cand_path)
    if bkey["collections"] != ckey["collections"]:
        raise SystemExit("the two raw files were scored on different collections")
    extra = {n: load(p)[0] for n, p in others.items()}
    ood = [c for c in ckey["collections"] if c != REFERENCE and (c, "shape") in cand]
    names = [REFERENCE] + ood
    head = ["collection", "refined", "base shape"] + list(extra) + ["candidate shape",
            "candidate - base [95 %]", "verdict", "ratio base -> candidate", "> 10 cm refined / base / candidate"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    ref_b, ref_c = rmse(base[REFERENCE, "shape"]), rmse(cand[REFERENCE, "shape"])
    rows = {}
    for c in names:
        b, k, r = base[c, "shape"], cand[c, "shape"], cand[c, "refined"]
        p = paired_difference(b, k)
        rows[c] = p
        far = [np.mean(x > FAR_CM) * 100 for x in (r, b, k)]
        cells = [c, f"{rmse(r):.2f}", f"{rmse(b):.2f}"] + [f"{rmse(e[c, 'shape']):.2f}" for e in extra.values()]
        cells += [f"{rmse(k):.2f}", f"{p['diff_cm']:+.2f} [{p['low_cm']:+.2f}, {p['high_cm']:+.2f}]",
                  p["verdict"] if c != REFERENCE else "-",
                  f"{rmse(b) / ref_b:.3f} -> {rmse(k) / ref_c:.3f}", " / ".join(f"{f:.1f} %" for f in far)]
        print("| " + " | ".join(cells) + " |")
    mean_b = np.mean([rmse(base[c, "shape"]) for c in ood])
    mean_c = np.mean([rmse(cand[c, "shape"]) for c in ood])
    big_b = max(ood, key=lambda c: rmse(base[c, "shape"]))
    big_c = max(ood, key=lambda c: rmse(cand[c, "shape"]))
    heavy = [c for c in ood if np.mean(cand[c, "refined"] > FAR_CM) >= 0.05]
    halved = [c for c in heavy if np.mean(cand[c, "shape"] > FAR_CM) <= np.mean(cand[c, "refined"] > FAR_CM) / 2]
    print()
    print(f"- mean OOD shape RMSE: base {mean_b:.3f} -> candidate {mean_c:.3f} cm")
    print(f"- OOD sets: candidate better beyond the interval on "
          f"{sum(rows[c]['verdict'] == 'better' for c in ood)}, worse on "
          f"{sum(rows[c]['verdict'] == 'worse' for c in ood)} of {len(ood)}")
    # Two views with the multiplicity of the OOD sets accounted for (reported, not a
    # test's rule unless a pre-registration names them): each set at the Bonferroni level
    # 1 - 0.05 / (number of sets), and all OOD scans pooled into one paired interval.
    strict = {c: paired_difference(base[c, "shape"], cand[c, "shape"], level=1 - 0.05 / len(ood)) for c in ood}
    print(f"- OOD sets beyond a Bonferroni interval ({100 * (1 - 0.05 / len(ood)):.2f} %): better on "
          f"{sum(strict[c]['verdict'] == 'better' for c in ood)}, worse on "
          f"{sum(strict[c]['verdict'] == 'worse' for c in ood)} of {len(ood)}")
    pooled = paired_difference(np.concatenate([base[c, "shape"] for c in ood]),
                               np.concatenate([cand[c, "shape"] for c in ood]))
    print(f"- all {sum(len(base[c, 'shape']) for c in ood)} OOD scans pooled: RMSE candidate - base "
          f"{pooled['diff_cm']:+.3f} [{pooled['low_cm']:+.3f}, {pooled['high_cm']:+.3f}] cm ({pooled['verdict']})")
    print(f"- largest ratio: base {rmse(base[big_b, 'shape']) / ref_b:.3f} ({big_b}) -> candidate "
          f"{rmse(cand[big_c, 'shape']) / ref_c:.3f} ({big_c})")
    for label, e in (("base", base), ("candidate", cand)):
        better = sum(rmse(e[c, "shape"]) < rmse(e[c, "refined"]) for c in ood)
        print(f"- {label}: OOD sets better than refined (point estimate) {better} of {len(ood)}")
    print(f"- candidate: far share halved on {len(halved)} of {len(heavy)} sets where refined has >= 5 % "
          f"> {FAR_CM:g} cm ({', '.join(heavy) or 'none'})")


if __name__ == "__main__":
    pos = [a for a in sys.argv[1:] if "=" not in a]
    kw = dict(a.split("=", 1) for a in sys.argv[1:] if "=" in a)
    if len(pos) != 2:
        raise SystemExit(__doc__)
    main(pos[0], pos[1], kw)
