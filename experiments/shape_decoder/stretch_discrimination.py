"""Does a herd's shape model tell the real scan's failure from a real animal?

    python experiments/shape_decoder/stretch_discrimination.py ROOT [ROOT ...] [shift=0.12]
        [floor=0.0192] [n_train=120] [n_test=40]

ROOT: a generated data set (ROOT/train and ROOT/test in the original layout, as
`python -m semkp.synthesize` writes). For each: the shape model (semkp.shape.ShapeModel)
fitted on the first n_train training annotations, then the d2 of the first n_test test
annotations as they are, and with the fore leg tops moved `shift` m ahead (-y) and the
hind ones `shift` m behind (+y): the failure the bundled model showed on a real scan
(a leg base ~24 cm too long). Prints the herd's leg-base spread, the median d2 of both,
and the AUROC of d2 as a test of "stretched" (0.5: the model cannot tell them apart).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from semkp import io
from semkp.inference.uncertainty import auroc
from semkp.scan import CATTLE
from semkp.shape import ShapeModel

FORE, HIND = [1, 4], [0, 5]   # the cattle schema's fore and hind leg tops


def stretch(X: np.ndarray, shift: float) -> np.ndarray:
    """Configurations (N, m, 3) m with the fore leg tops `shift` m ahead (-y) and the
    hind ones `shift` m behind (+y): the leg base 2 * shift longer."""
    S = np.array(X, dtype=np.float64)
    S[:, FORE, 1] -= shift
    S[:, HIND, 1] += shift
    return S


def annotations(folder: Path, n: int) -> np.ndarray:
    files = sorted((folder / io.ANNOTATIONS).glob("*.csv"))[:n]
    return np.stack([io.read_annotations(f, CATTLE.m) for f in files]).astype(np.float64)


def main(argv) -> int:
    roots = [Path(a) for a in argv if "=" not in a]
    o = dict(a.split("=", 1) for a in argv if "=" in a)
    shift, floor = float(o.get("shift", 0.12)), float(o.get("floor", 0.0192))
    print("| data set | training annotations | leg base sd (cm) | fore legs' y difference sd (cm) "
          "| median d2: as annotated | legs stretched | AUROC of d2 |")
    print("|---|---|---|---|---|---|---|")
    for root in roots:
        K = annotations(root / "train", int(o.get("n_train", 120)))
        T = annotations(root / "test", int(o.get("n_test", 40)))
        model = ShapeModel.fit(K, CATTLE.flip_permutation, floor=floor)
        a, b = model.d2(T), model.d2(stretch(T, shift))
        base = np.linalg.norm(K[:, FORE].mean(1) - K[:, HIND].mean(1), axis=1)
        fy = K[:, 1, 1] - K[:, 4, 1]
        score = auroc(np.concatenate([a, b]), np.r_[np.zeros(len(a), bool), np.ones(len(b), bool)])
        print(f"| {root} | {len(K)} | {100 * base.std():.1f} | {100 * fy.std():.1f} | "
              f"{np.median(a):.1f} | {np.median(b):.1f} | {score:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
