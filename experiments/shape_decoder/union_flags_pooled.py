"""Exploration: issue 27's scan flag (RMSE > 10 cm) pooled over today's models.

    python experiments/shape_decoder/union_flags_pooled.py

One checkpoint's 480 out-of-distribution scans hold 0-5 scans beyond 10 cm, too few for an
AUROC. This pools the transfer runs of every model decoded with the decoder adopted since
the thirteenth (heat fit, mirror heats): each (model, decoder) pair's 20 OOD collections x
24 scans, the scans of one collection shared between the models (so the pooled scans
are not independent draws). Per pair and pooled: scans beyond 10, 8 and 6 cm, and the AUROC
of the plausibility (the decoded configuration's energy) and of the lowest peak heat as
their flag (semkp.inference.evaluate.scan_flags).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from compare_transfer import REFERENCE, load  # noqa: E402
from semkp.inference.evaluate import scan_flags  # noqa: E402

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


def scans(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(per-scan RMSE (S,) cm by the shape decoder, confidence (S, 6), plausibility (S,))
    over the OOD collections of one run file."""
    d = np.load(path, allow_pickle=True)
    _, key = load(str(path))
    ood = [c for c in key["collections"] if c != REFERENCE]
    e = np.concatenate([d[f"{c}__errors__shape"] for c in ood])
    return (np.sqrt((e ** 2).mean(1)), np.concatenate([d[f"{c}__confidence"] for c in ood]),
            np.concatenate([d[f"{c}__plausibility"] for c in ood]))


def line(name: str, r, c, p) -> str:
    cells = [name, str(r.size)]
    for limit in LIMITS:
        f = scan_flags(r, c, p, limit)
        cells += [str(f["n_bad"]), f"{f['auroc_plausibility']:.3f} / {f['auroc_peak_heat']:.3f}" if f["n_bad"] else "-"]
    return "| " + " | ".join(cells) + " |"


def main() -> None:
    print("| model (decoder of its recipe) | OOD scans | "
          + " | ".join(f"> {g:g} cm | AUROC plausibility / peak heat" for g in LIMITS) + " |")
    print("|---|---|" + "---|---|" * len(LIMITS))
    pooled = []
    for rel, name in RUNS:
        path = EXP / rel
        if not path.is_file():
            print(f"| {name} | missing: {rel} |")
            continue
        r, c, p = scans(path)
        pooled.append((r, c, p))
        print(line(name, r, c, p))
    r, c, p = (np.concatenate(x) for x in zip(*pooled))
    print(line(f"**pooled ({len(pooled)} models)**", r, c, p))


if __name__ == "__main__":
    main()
