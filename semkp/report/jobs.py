"""The Job of a report (one job folder of a multirun) and the choice keys and orders
that every table and figure share."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

BACKBONE_NAMES = {"pointnet2": "PointNet++", "kpconv": "KPConv"}
AUG_ORDER = ["none", "calibration", "dropout", "scale", "flip", "shear_forward", "shear_sideway", "all"]
SPLIT_ORDER = ["full", "n200", "n100", "n50"]
CELL_ORDER = ["none_50", "all_50", "all_150", "none_150"]
CELL_KEY = "experiment/table_rmse_cell"
CURVES = ("train/loss", "val/loss", "val/kp_rmse", "test_curve/loss")
#: Value overrides that change what a job logs, not what it trains: jobs that differ only
#: in these still pool into one cell (see reading.split_variants).
LOGGING_ONLY = ("data.test_curve",)


def backbone_base(backbone: str) -> str:
    """The backbone of a row, without its variant: "kpconv [aug.x=1]" -> "kpconv"."""
    return str(backbone).partition(" [")[0]


def backbone_label(backbone: str) -> str:
    """The row name of a backbone choice: "KPConv", or for jobs that ran other values
    than the rest (reading.split_variants) "KPConv [aug.calibration.enabled=False]"."""
    base = backbone_base(backbone)
    return BACKBONE_NAMES.get(base, base) + str(backbone)[len(base):]


@dataclass
class Job:
    """One job folder of a multirun: what it ran and what it measured."""
    dir: Path
    num: int
    overrides: list[str]
    choices: dict[str, str]
    config: dict
    status: str = "failed"            # ok | failed | incomplete | missing | superseded
    sweep: str = ""                   # the multirun folder's name, when a report reads several
    code: dict = field(default_factory=dict)  # status.json's code version (semkp.provenance)
    error: str = ""
    final: dict[str, float] = field(default_factory=dict)   # test/..., val/kp_rmse_best, ...
    curves: dict[str, dict[int, float]] = field(default_factory=dict)  # key -> {epoch: value}
    # (fault, severity) -> row of RUN/robustness/robustness.json (+ the threshold); {} if none
    robustness: dict[tuple[str, str], dict] = field(default_factory=dict)

    @property
    def seed(self):
        return self.config.get("seed")

    @property
    def task(self) -> str:
        return str(self.config.get("task_name") or "")

    @property
    def label(self) -> str:
        return f"{self.sweep}/{self.num}" if self.sweep else str(self.num)

    def get(self, key: str, default=None):
        return self.choices.get(key, default)
