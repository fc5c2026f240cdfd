"""Loggers whose curves survive a crash and continue when the run resumes.

Lightning's CSVLogger deletes `metrics.csv` whenever a logger starts in a folder that
has one (lightning.fabric's `_ExperimentWriter._check_log_dir_exists`), so a resumed run
(`ckpt_path=last` or `resume=RUN_DIR`) would lose every row before the crash, and it
writes rows only every 100 steps, so a killed run loses the unflushed ones. Here:

- `CSVLogger` keeps the file; `semkp.train` calls `start(step)` before fitting: a fresh
  run (step None) starts the file afresh as Lightning does, a resumed one keeps the rows
  its checkpoint holds (logged at a step < the checkpoint's global step) and drops those
  of the epoch that was cut off (it is trained again). Rows are written as they are
  logged (metrics are logged per epoch: a few appends per epoch). Lightning's format.
- `TensorBoardLogger` flushes the event file after each `log_metrics` (TensorBoard's
  writer otherwise holds up to two minutes of events in memory); a resumed run writes a
  new event file in the same folder, which TensorBoard reads as one continuing curve.
"""
from __future__ import annotations

import csv

from lightning.fabric.utilities.rank_zero import rank_zero_only
from lightning.pytorch.loggers import CSVLogger as _CSVLogger
from lightning.pytorch.loggers.logger import rank_zero_experiment
from lightning.pytorch.loggers import TensorBoardLogger as _TensorBoardLogger
from lightning.pytorch.loggers.csv_logs import ExperimentWriter as _ExperimentWriter

from semkp.io import atomic_path


class _KeepingWriter(_ExperimentWriter):
    """Lightning's CSV writer, but an existing metrics.csv is kept (rows appended)."""

    def _check_log_dir_exists(self) -> None:
        if self._fs.isfile(self.metrics_file_path):
            with self._fs.open(self.metrics_file_path, "r", newline="") as f:
                self.metrics_keys = list(next(csv.reader(f), []))

    def start(self, step: int | None) -> None:
        """Keep only the rows logged at steps < `step` (all gone when None)."""
        path = self.metrics_file_path
        if step is None or not self._fs.isfile(path):
            if self._fs.isfile(path):
                self._fs.rm_file(path)
            self.metrics_keys = []
            return
        with self._fs.open(path, "r", newline="") as f:
            reader = csv.DictReader(f)
            keys, rows = list(reader.fieldnames or []), list(reader)
        kept = [r for r in rows if _step_of(r) < step]
        if len(kept) != len(rows):
            with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=keys)
                writer.writeheader()
                writer.writerows(kept)
        self.metrics_keys = keys


def _step_of(row: dict) -> float:
    try:
        return float(row.get("step") or "inf")
    except ValueError:
        return float("inf")


class CSVLogger(_CSVLogger):
    """lightning's CSVLogger that keeps earlier rows on resume (see the module docstring)."""

    def __init__(self, *args, flush_logs_every_n_steps: int = 1, **kwargs):
        super().__init__(*args, flush_logs_every_n_steps=flush_logs_every_n_steps, **kwargs)

    @property
    @rank_zero_experiment
    def experiment(self) -> _KeepingWriter:
        if self._experiment is None:
            self._fs.makedirs(self.root_dir, exist_ok=True)
            self._experiment = _KeepingWriter(log_dir=self.log_dir)
        return self._experiment

    @rank_zero_only
    def start(self, step: int | None) -> None:
        """Before fit: None for a fresh run, else the resumed checkpoint's global step."""
        self.experiment.start(step)


class TensorBoardLogger(_TensorBoardLogger):
    """lightning's TensorBoardLogger that flushes after each log_metrics call."""

    @rank_zero_only
    def log_metrics(self, metrics, step=None) -> None:
        super().log_metrics(metrics, step)
        self.experiment.flush()
