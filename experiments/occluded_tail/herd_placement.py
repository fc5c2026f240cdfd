"""How well a keypoint can be placed from the other five at all: the shape model's own
regression (ShapeModel.place_missing) on true configurations, for the default herd (each
leg swings on its own) and for a herd that walks (conf/synthetic/walk_v5.yaml: the four
swings of one walk).

    python experiments/occluded_tail/herd_placement.py [n_train=274] [n_test=136]

Keypoints only (the generator's animals and their annotated keypoints, no scans): a shape
model fitted as training fits it (semkp.shape.fit's floor range's lower end and
BUILD_SIGMA) on the train cohort's first n_train animals of each preset, scored on the
test cohort's first n_test: the RMSE of each keypoint placed from the other five true
ones, in cm, under both herds' models.
"""
import sys

import numpy as np

from semkp.scan import CATTLE
from semkp.shape.fit import BUILD_SIGMA, FLOOR_RANGE, rmse_cm
from semkp.shape.model import ShapeModel
from semkp.synthetic.body import build_body
from semkp.synthetic.collection import draw_collection
from semkp.synthetic.config import load_preset
from semkp.synthetic.generate import draw_animal


def herd(preset: str, cohort: str, n: int) -> np.ndarray:
    g = load_preset(preset)
    coll = draw_collection(g, cohort)
    return np.stack([build_body(draw_animal(g, coll, i)[0]).keypoints for i in range(n)]).astype(np.float64)


def main(n_train: int = 274, n_test: int = 136) -> None:
    perm = CATTLE.flip_permutation
    data = {p: (herd(p, "train", n_train), herd(p, "test", n_test)) for p in ("default", "walk_v5")}
    models = {p: ShapeModel.fit(tr, perm, floor=FLOOR_RANGE[0], build_sigma=BUILD_SIGMA)
              for p, (tr, _) in data.items()}
    print(f"RMSE (cm) of each keypoint placed from the other five true ones; shape models fitted on "
          f"{n_train} animals, scored on {n_test} of each herd's test cohort")
    print("| test herd | shape model | " + " | ".join(CATTLE.names) + " |")
    print("|---|---|" + "---|" * 6)
    for tp, (_, te) in data.items():
        for mp, M in models.items():
            e = [rmse_cm(M.place_missing(te, j)[:, None], te[:, j, None]) for j in range(6)]
            print(f"| {tp} | {mp} | " + " | ".join(f"{v:.2f}" for v in e) + " |")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
