"""Figures of a `make train` run for this folder: curves.png from the run's CSV log and
heat_last.png, the last `val/heat` image of its TensorBoard log.

    .venv/bin/python experiments/train_cpu_default/make_figures.py RUN_DIR
"""
import io
import sys
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import csv

run, here = Path(sys.argv[1]), Path(__file__).resolve().parent
rows = list(csv.DictReader(open(run / "csv" / "metrics.csv")))


def series(key):
    """(epochs, values) of a metric logged once per epoch."""
    pts = [(int(r["epoch"]), float(r[key])) for r in rows if r.get(key) and r["epoch"]]
    return np.array([p[0] for p in pts]), np.array([p[1] for p in pts])


fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
for key, style in (("train/loss", "--"), ("val/loss", "-")):
    a.semilogy(*series(key), style, label=key)
a.set_xlabel("epoch"); a.set_ylabel("MSE"); a.legend()
b.plot(*series("val/kp_rmse"), "-o", ms=3, label="val/kp_rmse")
b.set_xlabel("epoch"); b.set_ylabel("keypoint RMSE (cm)"); b.set_ylim(0, 30); b.legend()
fig.savefig(here / "curves.png", dpi=90)

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
last = None
for f in sorted((run / "tensorboard").rglob("events.out.tfevents.*")):
    acc = EventAccumulator(str(f), size_guidance={"images": 0})
    acc.Reload()
    if "val/heat" in acc.Tags().get("images", []):
        last = acc.Images("val/heat")[-1]
if last is not None:
    (here / "heat_last.png").write_bytes(last.encoded_image_string)
    print("heat image of step", last.step)
