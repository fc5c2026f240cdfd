"""README's picture: one synthetic scan, the bundled model's keypoints and the true ones.

    python -m semkp.synthesize out=demo '~synthetic.cohorts.train' synthetic.cohorts.test=1 preprocess=false
    python docs/scan_picture.py demo/test/clouds/test_0000.ply docs/scan.png

The prediction is semkp.inference.predict's (`predict_scan`, conf/predict.yaml's options,
the bundled model: what `python -m semkp.inference.predict input=SCAN` writes as
NAME.png); the figure is its render (`semkp.viz.prediction_figure`) with the scan's
annotated keypoints (ROOT/annotations/NAME.csv) added as crosses.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from semkp import io, viz
from semkp.inference import load_model
from semkp.inference.predict import predict_scan


def main(scan: str, out: str) -> None:
    scan = Path(scan)
    predictor = load_model("pretrained")
    p = predict_scan(predictor, scan)
    truth = io.read_annotations(scan.parent.parent / "annotations" / f"{scan.stem}.csv",
                                predictor.schema.m)
    err_cm = 100 * np.linalg.norm(p.keypoints - truth, axis=1)
    title = (f"{p.name} (synthetic, {p.points.shape[0]} points): the bundled model's keypoints "
             f"(circles, labels = confidence) and the annotated ones (crosses); "
             f"RMSE {np.sqrt(np.mean(err_cm ** 2)):.1f} cm")
    viz.save_figure(viz.prediction_figure(p.points, p.heat, p.keypoints, predictor.schema.names,
                                          manual=truth, confidence=p.confidence, title=title), out)
    for name, e in zip(predictor.schema.names, err_cm):
        print(f"{name:16s} {e:5.1f} cm")


if __name__ == "__main__":
    main(*sys.argv[1:3])
