"""`python -m semkp.train backbone=kpconv aug=all`: fit, then test with the best checkpoint.

Hydra composes conf/train.yaml; every part is built with `hydra.utils.instantiate`
from its `_target_`. `train(cfg)` can be called without the CLI (tests do) and returns
the metrics; the CLI prints the run directory at the end.
"""
from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

import lightning as L
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from semkp.errors import SemkpError
from semkp.memory import keep_freed_memory
from semkp.scan import KeypointSchema

log = logging.getLogger("semkp.train")


def _instantiate_dict(cfg: DictConfig | None) -> list:
    """Instantiate every `_target_` entry of a {name: node} group (callbacks, loggers)."""
    if not cfg:
        return []
    return [instantiate(node) for node in cfg.values() if node and "_target_" in node]


def _resolve_ckpt(ckpt_path: str | None, output_dir: Path) -> str | None:
    if ckpt_path in (None, "", "null"):
        return None
    if ckpt_path == "last":
        last = output_dir / "checkpoints" / "last.ckpt"
        if not last.is_file():
            raise SemkpError("ckpt_path=last but this run has no last checkpoint", last)
        return str(last)
    if not Path(ckpt_path).is_file():
        raise SemkpError("checkpoint not found", ckpt_path)
    return ckpt_path


def checkpoint_meta(cfg: DictConfig) -> dict:
    """What a checkpoint must carry to be used without the training config (plain dict)."""
    plain = lambda node: OmegaConf.to_container(node, resolve=True) if node is not None else None
    return {
        "semkp_version": __import__("semkp").__version__,
        "backbone": plain(cfg.backbone),
        "keypoints": plain(cfg.keypoints),
        "target": plain(cfg.target),
        "n_points": int(OmegaConf.select(cfg, "data.source.generator.n_points", default=0) or 0) or None,
        "train_points": OmegaConf.select(cfg, "data.train_points", default=None),
    }


def set_torch_threads(cfg: DictConfig) -> int:
    """torch's intra-op threads in this process. `torch_threads: auto` leaves the cores
    the DataLoader workers need: on this 2-core machine two torch threads beside two
    busy workers spin-wait on each other and a PointNet++ step took 4.3 s instead of
    0.53 s with one thread (measured, batch 4, 8192 points)."""
    want = cfg.get("torch_threads", "auto")
    if want in (None, "auto"):
        devices = cfg.trainer.get("devices", 1)
        per_proc = (os.cpu_count() or 1) // (devices if isinstance(devices, int) and devices > 0 else 1)
        want = max(1, per_proc - int(OmegaConf.select(cfg, "data.num_workers", default=0) or 0))
    torch.set_num_threads(int(want))
    return int(want)


def train(cfg: DictConfig) -> dict[str, float]:
    """Fit and test as configured; returns {metric name: value} (train/val/test)."""
    L.seed_everything(cfg.seed, workers=True)
    set_torch_threads(cfg)
    keep_freed_memory()  # activations reuse freed pages instead of faulting in fresh ones
    output_dir = Path(cfg.paths.output_dir)
    schema = KeypointSchema.from_config(cfg.keypoints)
    net = instantiate(cfg.backbone, out_channels=schema.m)
    # _partial_ here and below: objects go in as-is (instantiate would turn a dataclass
    # or dict passed as a kwarg into a config node, which checkpoints cannot hold).
    datamodule = instantiate(cfg.data, _partial_=True)(precompute=net.make_precompute())
    model = instantiate(cfg.model, _partial_=True)(net=net, meta=checkpoint_meta(cfg))
    callbacks = _instantiate_dict(cfg.get("callbacks"))
    loggers = _instantiate_dict(cfg.get("logger"))
    trainer = instantiate(cfg.trainer, callbacks=callbacks, logger=loggers or False)
    if trainer.global_rank == 0:
        output_dir.mkdir(parents=True, exist_ok=True)
        OmegaConf.save(cfg, output_dir / "config.yaml", resolve=False)
    ckpt_path = _resolve_ckpt(cfg.get("ckpt_path"), output_dir)
    metrics: dict[str, float] = {}
    if cfg.get("train", True):
        trainer.fit(model, datamodule=datamodule, ckpt_path=ckpt_path)
        metrics.update({k: float(v) for k, v in trainer.callback_metrics.items()})
    if cfg.get("test", True):
        best = getattr(trainer.checkpoint_callback, "best_model_path", "") if trainer.checkpoint_callback else ""
        if not best or cfg.trainer.get("fast_dev_run"):
            best = None  # fast_dev_run saves no checkpoint: test the weights in memory
        trainer.test(model, datamodule=datamodule, ckpt_path=best)
        metrics.update({k: float(v) for k, v in trainer.callback_metrics.items()})
    for lg in loggers:
        lg.finalize("success")
    return metrics


def main(cfg: DictConfig) -> float | None:
    """CLI body: run, print the run dir, return the metric a sweeper would optimise."""
    try:
        metrics = train(cfg)
    except SemkpError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(1)
    out = cfg.paths.output_dir
    if L.fabric.utilities.rank_zero.rank_zero_only.rank == 0:
        shown = {k: round(v, 4) for k, v in metrics.items()
                 if k.split("/")[-1] in ("loss", "kp_rmse", "kp_rmse_best", "pck5", "pck10")}
        print(f"metrics: {shown}")
        print(f"run directory: {out}")
    return metrics.get("val/kp_rmse_best")


if __name__ == "__main__":
    import hydra
    from semkp.cli import CONF_DIR

    hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="train")(main)()
