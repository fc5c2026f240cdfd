"""Callbacks of conf/callbacks/ (and loggers of conf/logger/), found by their config name.

Lightning's `trainer.checkpoint_callback` is the first ModelCheckpoint in the list, so
which checkpoint counted as "best" used to depend on the order of the YAML keys. Every
object semkp.train instantiates from a {name: node} group is tagged with its name, and
code that needs a particular one asks for it by that name.
"""
from __future__ import annotations

from hydra.utils import instantiate
from omegaconf import DictConfig

#: conf/callbacks/default.yaml's ModelCheckpoint that keeps the best val/kp_rmse epoch:
#: the checkpoint training tests, robustness calibrates and pretrained.export exports.
BEST_CHECKPOINT = "model_checkpoint"


def instantiate_named(cfg: DictConfig | None) -> list:
    """Instantiate every `_target_` entry of a {name: node} group; each object carries its
    name as `semkp_name`."""
    if not cfg:
        return []
    out = []
    for name, node in cfg.items():
        if node and "_target_" in node:
            obj = instantiate(node)
            obj.semkp_name = str(name)
            out.append(obj)
    return out


def find_callback(trainer, name: str = BEST_CHECKPOINT):
    """The trainer's callback configured under `name`, or None."""
    for cb in getattr(trainer, "callbacks", None) or []:
        if getattr(cb, "semkp_name", None) == name:
            return cb
    return None
