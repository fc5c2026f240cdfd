"""`python -m semkp.train backbone=kpconv aug=all`: fit, then test with the best checkpoint.

Hydra composes conf/train.yaml; every part is built with `hydra.utils.instantiate`
from its `_target_`. `train(cfg)` can be called without the CLI (tests do) and returns
the metrics; the CLI prints the run directory at the end.
"""
from __future__ import annotations

import logging
import os
import sys
import warnings
from pathlib import Path

import lightning as L
import torch
import yaml
from hydra.utils import instantiate
from lightning.pytorch.plugins.io import TorchCheckpointIO
from omegaconf import DictConfig, ListConfig, OmegaConf

from semkp.errors import SemkpError
from semkp.io import atomic_path, remove_stale_temps
from semkp.memory import keep_freed_memory
from semkp.scan import KeypointSchema
from semkp.callbacks import BEST_CHECKPOINT, find_callback, instantiate_named

log = logging.getLogger("semkp.train")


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
    """What a checkpoint must carry to be used without the training config (plain dict).
    The model and schema come from the config; `n_points` and `train_points` are filled
    in by the LightningModule from the data module, which read the scans."""
    plain = lambda node: OmegaConf.to_container(node, resolve=True) if node is not None else None
    return {
        "semkp_version": __import__("semkp").__version__,
        "backbone": plain(cfg.backbone),
        "keypoints": plain(cfg.keypoints),
        "target": plain(cfg.target),
        "n_points": None,
        "train_points": None,
    }


def set_torch_threads(cfg: DictConfig) -> int:
    """torch's intra-op threads in this process. `torch_threads: auto` leaves the cores
    the DataLoader workers need: on this 2-core machine two torch threads beside two
    busy workers spin-wait on each other and a PointNet++ step took 4.3 s instead of
    0.53 s with one thread (measured, batch 4, 8192 points)."""
    from semkp.cli import set_threads
    want = cfg.get("torch_threads", "auto")
    if want in (None, "auto"):
        devices = cfg.trainer.get("devices", 1)
        per_proc = (os.cpu_count() or 1) // (devices if isinstance(devices, int) and devices > 0 else 1)
        want = max(1, per_proc - int(OmegaConf.select(cfg, "data.num_workers", default=0) or 0))
    try:  # the one place torch's thread count is checked and set
        return set_threads(want, "train")
    except ValueError:  # train's key takes `auto` where the inference apps take null
        raise SemkpError(f"torch_threads={want!r}, expected auto or a positive whole number") from None


class AtomicCheckpointIO(TorchCheckpointIO):
    """Lightning's torch.save of checkpoints, through a temp file renamed into place: a
    run killed while writing last.ckpt keeps the previous last.ckpt whole (Lightning
    writes the final name directly)."""

    def save_checkpoint(self, checkpoint, path, storage_options=None) -> None:
        if "://" in str(path):  # remote file systems: Lightning's own way
            return super().save_checkpoint(checkpoint, path, storage_options)
        with atomic_path(path) as tmp:
            super().save_checkpoint(checkpoint, tmp, storage_options)


def _checkpoint_step(path: str) -> int:
    """The global step a Lightning checkpoint was saved at (this run's own file)."""
    try:
        return int(torch.load(path, map_location="cpu", weights_only=False, mmap=True)["global_step"])
    except Exception as e:
        raise SemkpError(f"checkpoint is unreadable ({type(e).__name__}: {e}); resume from "
                         "another one (ckpt_path=PATH) or start afresh", path) from None


def _resumed_init_from(path: str) -> dict | None:
    """The `init_from` record of the checkpoint a run resumes from (None if it has none)."""
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
        return ckpt["hyper_parameters"]["meta"].get("init_from")
    except Exception:  # _checkpoint_step reports an unreadable checkpoint
        return None


def build_network(cfg: DictConfig, resuming: bool = False):
    """The backbone for cfg's keypoint schema, with `init_from`'s weights when set
    (semkp.finetune: weights only; a new output layer for another schema). Returns
    (net, InitReport | None, modules to freeze). A resumed run (`resuming`) takes its
    weights from its own checkpoint, so init_from is not read again; freeze= still
    applies (the optimiser state holds only the unfrozen parameters)."""
    from semkp.finetune import init_network, parse_freeze, parts_to_freeze
    schema = KeypointSchema.from_config(cfg.keypoints)
    net = instantiate(cfg.backbone, out_channels=schema.m)
    init_from = cfg.get("init_from")
    report = None
    if init_from not in (None, "", "null"):
        if resuming:
            log.info("init_from=%s: not loaded, the run resumes from its own checkpoint", init_from)
        else:
            report = init_network(net, OmegaConf.to_container(cfg.backbone, resolve=True), schema,
                                  str(init_from), OmegaConf.to_container(cfg.target, resolve=True))
    frozen = parse_freeze(cfg.get("freeze"))
    if frozen and init_from in (None, "", "null"):
        raise SemkpError(f"freeze={','.join(frozen)} needs init_from=CKPT|pretrained: frozen "
                         "random weights would never learn")
    modules = parts_to_freeze(net, frozen)
    if frozen:
        n = sum(p.numel() for m in modules for p in m.parameters())
        log.info("freeze: %s of %s (%d parameters) fixed, BatchNorm statistics kept",
                 ", ".join(frozen), type(net).__name__, n)
        if report is not None:
            report.frozen = frozen
    return net, report, modules


def after_training_steps(cfg: DictConfig) -> list:
    """The experiment's post-training steps, in config order: each entry of the
    `after_training` node (`{name: {_target_: module.function}}`, as callbacks are named;
    null disables one) as a callable `step(cfg, trainer, datamodule) -> {metric: value}`.
    Built before fitting, so a misspelt `_target_` fails before the epochs are spent."""
    steps = cfg.get("after_training") or {}
    return [instantiate(node, _partial_=True) for node in steps.values() if node is not None]


def train(cfg: DictConfig) -> dict[str, float]:
    """Fit and test as configured; returns {metric name: value} (train/val/test)."""
    L.seed_everything(cfg.seed, workers=True)
    set_torch_threads(cfg)
    keep_freed_memory()  # activations reuse freed pages instead of faulting in fresh ones
    output_dir = Path(cfg.paths.output_dir)
    ckpt_path = _resolve_ckpt(cfg.get("ckpt_path"), output_dir)
    net, init_report, frozen = build_network(cfg, resuming=ckpt_path is not None)
    meta = checkpoint_meta(cfg)
    if init_report is not None:  # which weights this run started from, in its checkpoints
        meta["init_from"] = init_report.as_meta()
    elif ckpt_path and cfg.get("init_from") not in (None, "", "null"):  # resumed: keep the record
        meta["init_from"] = _resumed_init_from(ckpt_path)
    # _partial_ here and below: objects go in as-is (instantiate would turn a dataclass
    # or dict passed as a kwarg into a config node, which checkpoints cannot hold).
    datamodule = instantiate(cfg.data, _partial_=True)(precompute=net.make_precompute())
    model = instantiate(cfg.model, _partial_=True)(net=net, meta=meta)
    model.freeze_parts(frozen)
    callbacks = instantiate_named(cfg.get("callbacks"))
    after_training = after_training_steps(cfg)
    loggers = instantiate_named(cfg.get("logger"))
    status = "failed"
    try:
        extra = {} if "plugins" in cfg.trainer else {"plugins": [AtomicCheckpointIO()]}
        trainer = instantiate(cfg.trainer, callbacks=callbacks, logger=loggers or False, **extra)
        if trainer.global_rank == 0:
            remove_stale_temps(output_dir / "checkpoints")  # a kill mid-write leaves only a temp
            output_dir.mkdir(parents=True, exist_ok=True)
            OmegaConf.save(cfg, output_dir / "config.yaml", resolve=False)
        resumed_step = _checkpoint_step(ckpt_path) if ckpt_path else None
        for lg in loggers:  # semkp.loggers.CSVLogger: keep the rows the checkpoint holds
            if hasattr(lg, "start") and cfg.get("train", True):
                lg.start(resumed_step)
        metrics: dict[str, float] = {}
        if cfg.get("train", True):
            with warnings.catch_warnings():
                if frozen:  # freeze=: its BatchNorm layers are in eval mode on purpose
                    warnings.filterwarnings("ignore", r"Found \d+ module\(s\) in eval mode")
                trainer.fit(model, datamodule=datamodule, ckpt_path=ckpt_path)
            metrics.update({k: float(v) for k, v in trainer.callback_metrics.items()})
        if cfg.get("test", True):
            best = getattr(find_callback(trainer, BEST_CHECKPOINT), "best_model_path", "")
            if not best or cfg.trainer.get("fast_dev_run"):
                best = None  # fast_dev_run saves no checkpoint: test the weights in memory
            trainer.test(model, datamodule=datamodule, ckpt_path=best)
            metrics.update({k: float(v) for k, v in trainer.callback_metrics.items()})
            if trainer.global_rank == 0:
                _store_shape_decoder(model, output_dir)
        for step in after_training:  # the experiment's own steps (e.g. robustness's faults)
            metrics.update(step(cfg, trainer, datamodule) or {})
        status = "success"
    finally:  # close the event files also when the run fails (a multirun goes on)
        for lg in loggers:
            try:
                lg.finalize(status)
            except Exception:  # pragma: no cover - never hide the run's own error
                log.exception("could not close logger %s", type(lg).__name__)
    return metrics


def _store_shape_decoder(model, output_dir: Path) -> None:
    """Write the shape decoder fitted when testing (semkp.module._prepare_decoder) into
    the run's checkpoints, so predict / evaluate / robustness / annotate decode with it."""
    from semkp.inference import update_checkpoint_meta
    meta = model.hparams.get("meta") or {}
    if not meta.get("shape_decoder"):
        return
    keys = {k: meta[k] for k in ("shape_decoder", "shape_decoder_fit") if k in meta}
    for path in sorted((output_dir / "checkpoints").glob("*.ckpt")):
        update_checkpoint_meta(path, keys)
    fit = meta.get("shape_decoder_fit") or {}
    log.info("shape decoder: weight %s, missing heat %s, shape_refine %s m^2, floor %s "
             "(validation RMSE: %s; by shape_refine: %s)", fit.get("weight"), fit.get("missing_heat"),
             fit.get("shape_refine"), fit.get("floor"), fit.get("val_rmse_cm"),
             fit.get("val_rmse_cm_by_shape_refine"))


# ----------------------------------------------------------------------------- resume
def restore_run(run_dir: str | Path, overrides: list[str] = ()) -> DictConfig:
    """The config of the run in `run_dir` (its saved config.yaml), set to resume it from
    its last.ckpt into the same directory. `overrides` (`key=value` of plain values, e.g.
    `trainer.max_epochs=60`) are applied on top; group choices (`backbone=...`) are
    refused: the resumed run is the same experiment."""
    run_dir = Path(run_dir).expanduser().resolve()
    saved = run_dir / "config.yaml"
    if not saved.is_file():
        raise SemkpError("resume=RUN_DIR: no config.yaml of a semkp.train run there", run_dir)
    if not (run_dir / "checkpoints" / "last.ckpt").is_file():
        raise SemkpError("resume=RUN_DIR: the run has no checkpoints/last.ckpt to resume from "
                         "(it was killed before its first epoch ended: start it afresh)", run_dir)
    try:
        cfg = OmegaConf.load(saved)
    except Exception as e:
        raise SemkpError(f"unreadable config ({type(e).__name__}: {e})", saved) from None
    _fill_new_model_keys(cfg, saved)
    for item in overrides:
        key, sep, value = item.lstrip("+").partition("=")
        if not sep:
            raise SemkpError(f"resume: override '{item}' is not key=value")
        if key == "resume" or key.startswith("hydra.") or key.startswith("~"):
            continue
        current = OmegaConf.select(cfg, key, default=None, throw_on_missing=False)
        if isinstance(current, (DictConfig, ListConfig)) or (current is None and "." not in key):
            raise SemkpError(f"resume: '{item}' changes a config group or a section; a resumed "
                             "run keeps its config (plain values such as trainer.max_epochs=N "
                             "may change)", saved)
        OmegaConf.update(cfg, key, yaml.safe_load(value) if value else None, force_add=True)
    cfg.paths.output_dir = str(run_dir)
    cfg.ckpt_path = "last"
    cfg.resume = None
    return cfg


def _fill_new_model_keys(cfg: DictConfig, saved: Path) -> None:
    """Keys of conf/model/default.yaml that a run's saved config lacks (it was written by
    older code): set to today's defaults, each named on stderr. The module takes them
    as arguments without Python defaults (one default per key, in the YAML), so an
    older run could not be resumed otherwise."""
    from semkp.cli import CONF_DIR
    if not isinstance(cfg.get("model"), DictConfig):
        return
    today = OmegaConf.to_container(OmegaConf.load(Path(CONF_DIR) / "model" / "default.yaml"),
                                   resolve=False)   # unresolved: an interpolation stays one
    added = [k for k in today if k not in cfg.model]
    for k in added:
        cfg.model[k] = today[k]
    if added:
        print(f"resume: {saved} predates " + ", ".join(f"model.{k}" for k in added)
              + "; today's defaults are used (" + ", ".join(f"{k}={today[k]}" for k in added)
              + ")", file=sys.stderr)


# ----------------------------------------------------------------------------- CLI
def _is_multirun() -> bool:
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode
        return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN
    except Exception:  # pragma: no cover
        return False


def _write_status(out: Path, status: str, metrics: dict, error: str | None,
                  code: dict | None = None) -> None:
    """RUN/status.json: {"status": "ok"|"failed", "error": one line|null, "metrics": {...},
    "code": semkp.provenance.code_version()} (semkp.report reads it)."""
    import json
    finite = {k: (v if v == v and abs(v) != float("inf") else None) for k, v in metrics.items()}
    try:
        out.mkdir(parents=True, exist_ok=True)
        with atomic_path(out / "status.json") as tmp:
            tmp.write_text(json.dumps({"status": status, "error": error, "metrics": finite,
                                       "code": code}, indent=2, sort_keys=True) + "\n")
    except OSError as e:  # an unwritable run dir must not hide the run's own result
        print(f"warning: cannot write {out / 'status.json'} ({e})", file=sys.stderr)


def main(cfg: DictConfig) -> float | None:
    """CLI body: run, write RUN/status.json, print the run dir, return the metric a
    sweeper would optimise. A failing job writes its traceback to RUN/error.log and a
    one-line error to status.json; in a multirun the next job still runs (the exit
    status is 1 at the end), a single run exits 1 at once."""
    import traceback

    if cfg.get("resume"):
        from hydra.core.hydra_config import HydraConfig
        overrides = list(HydraConfig.get().overrides.task) if HydraConfig.initialized() else []
        try:
            cfg = restore_run(cfg.resume, overrides)
        except SemkpError as e:
            print(f"error: {e}", file=sys.stderr)
            raise SystemExit(1)
    out = Path(cfg.paths.output_dir)
    rank0 = L.fabric.utilities.rank_zero.rank_zero_only.rank == 0
    code = None
    try:
        from semkp.provenance import check_sweep_code, code_version
        if _is_multirun():  # every job of a sweep must run the code its first job ran
            from hydra.core.hydra_config import HydraConfig
            code = check_sweep_code(HydraConfig.get().sweep.dir)
        else:
            code = code_version()
        metrics = train(cfg)
    except Exception as e:
        one_line = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        if not isinstance(e, SemkpError):
            one_line = f"{type(e).__name__}: {one_line}"
        if rank0:
            try:
                out.mkdir(parents=True, exist_ok=True)
                (out / "error.log").write_text(traceback.format_exc())
            except OSError:
                pass
            _write_status(out, "failed", {}, one_line, code)
        log.error("run failed: %s (traceback in %s)", one_line, out / "error.log")
        print(f"error: {one_line}", file=sys.stderr)
        if _is_multirun():  # the sweep goes on; semkp.sweep_status counts the failure
            return None
        if isinstance(e, SemkpError):
            raise SystemExit(1)
        raise
    if rank0:
        _write_status(out, "ok", metrics, None, code)
        shown = {k: round(v, 4) for k, v in metrics.items()
                 if k.split("/")[-1] in ("loss", "kp_rmse", "kp_rmse_best", "pck5", "pck10")}
        print(f"metrics: {shown}")
        print(f"run directory: {out}")
    return metrics.get("val/kp_rmse_best")


def _cli() -> None:
    import hydra
    from semkp.cli import CONF_DIR

    argv = sys.argv[1:]
    # resume=RUN_DIR: Hydra's own files (.hydra/, the log) go to that run's folder too,
    # not to a fresh time-stamped one
    resume = [a.split("=", 1)[1] for a in argv if a.startswith("resume=")]
    if resume and resume[-1] and not any(a.startswith("hydra.run.dir=") for a in argv):
        sys.argv.append(f"hydra.run.dir={resume[-1]}")
    from semkp.sweep_status import FAILED
    hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="train")(main)()
    if FAILED:  # a multirun's failed jobs, whichever launcher ran them
        print(f"error: {len(FAILED)} job(s) failed: {', '.join(FAILED)} "
              "(see error.log in each)", file=sys.stderr)
        raise SystemExit(1)


if __name__ == "__main__":
    _cli()
