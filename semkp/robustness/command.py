"""`python -m semkp.robustness ckpt=A [ckpt=B ...] [faults=...] [input=DIR] [out=DIR]`:
what the rig's faults do to trained models, and whether their heat flags it.

    python -m semkp.robustness ckpt=RUN/checkpoints/last.ckpt            # the test cohort
    python -m semkp.robustness ckpt=A ckpt=B faults=drop_keypoint,kick out=DIR
    python -m semkp.robustness calibrate ckpt=RUN/checkpoints/last.ckpt  # validation scans

Every scan of the test cohort (the data config's `subset`, or the npz of `input=DIR`) is
run clean and under every fault and severity of conf/fault/default.yaml (semkp.robustness.faults:
exact definitions there), seeded by (seed, fault, scan). Errors are Euclidean,
in cm, against the clean scan's annotated keypoints. Per checkpoint, fault and severity:
  RMSE all            over every keypoint of every faulted input
  RMSE affected       over the affected keypoints (semkp.robustness.faults), and "clean": the same
                      (scan, keypoint) pairs without the fault
  PCK@r               share of all keypoints with error <= r (2, 5, 10 cm)
  heat affected       mean peak heat of the affected keypoints (and clean)
  flagged affected    share of the affected keypoints flagged low-confidence
                      (peak heat < the checkpoint's threshold, see below)
  AUROC               of 1 - peak heat for "error > 10 cm" over all keypoints
                      (0.5: the heat says nothing, 1: it ranks every bad one first)
With tta=K > 1 also the K-view answer (semkp.inference.tta): its RMSE, the AUROC of its peak heat
and of its spread.

Written to `out` (default RUN/robustness for one checkpoint, logs/robustness/DATE_TIME
for several): robustness.md (also printed), robustness.json, instances.csv (one row per
faulted input and keypoint) and fault_<name>.png (affected RMSE and peak heat against
severity, one line per checkpoint). Everything is computed before anything is written.

`calibrate` chooses each checkpoint's low-confidence threshold on the VALIDATION scans
under the same faults (semkp.inference.uncertainty.low_confidence_threshold: the peak heat below
which 90 % of the keypoints with error > 10 cm fall, pooled over every input and
keypoint) and stores it in the checkpoint (hyper_parameters.meta.low_confidence, with
the details in meta.low_confidence_calibration), rewriting the file atomically.
`semkp.inference.predict` and `semkp.inference.evaluate` then use it by default.
Training with experiment=robustness does both at its end: the experiment names
`after_training` as its post-training step (conf/experiment/robustness.yaml).

The parts are in semkp.robustness.run (Options, running the faults over a cohort),
semkp.robustness.metrics (the summary rows), semkp.robustness.outputs (tables, figures,
the written folder) and semkp.robustness.calibration (the threshold); this module holds
the command (`main`, `cli_arguments`; `python -m semkp.robustness` runs it through
semkp/robustness/__main__.py) and `after_training`.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Mapping, Sequence

from semkp.errors import SemkpError
from semkp.inference import Predictor, load_model
from semkp.robustness.calibration import calibrate_predictor, calibration_line, store_calibration
from semkp.robustness.outputs import checkpoint_label, evaluate_checkpoints
from semkp.robustness.run import Options


# ----------------------------------------------------------------------------- CLI
def _checkpoints(cfg) -> list[str]:
    ck = cfg.get("ckpt")
    if ck in (None, "", "???"):
        raise SemkpError("robustness needs ckpt=PATH (a checkpoint written by semkp.train; "
                         "several: ckpt=A ckpt=B)")
    return [str(c) for c in ck] if not isinstance(ck, str) and hasattr(ck, "__iter__") else [str(ck)]


def _scan_paths(cfg, predictor: Predictor, subset: str) -> tuple[list[Path], str]:
    """The npz files of `input=DIR`, else the data config's subset (built with the
    checkpoint's schema and target), and a description."""
    from semkp.data import check_keypoint_count, find_scans
    if cfg.get("input") not in (None, ""):
        files = find_scans(cfg.input)
        check_keypoint_count(files, predictor.schema.m)
        return files, str(cfg.input)
    from semkp.data import datamodule_for_checkpoint
    dm = datamodule_for_checkpoint(cfg.data, predictor.meta)
    if subset not in dm.files:
        raise SemkpError(f"subset={subset}: expected train, val or test")
    return list(dm.files[subset]), f"{cfg.data.source.kind} data, {subset} set"


def _predictors(cfg) -> list[Predictor]:
    preds = [load_model(c, cfg.get("device", "cpu"), cfg.get("min_points"), mirror=bool(cfg.get("mirror", True)))
             for c in _checkpoints(cfg)]
    for p in preds:  # the shape decoder's joint refinement over each checkpoint's own
        p.set_decoder_overrides(cfg.get("shape_refine"), cfg.get("heat_fit"), cfg.get("missing_cameras"))
    names = {p.schema.names for p in preds}
    if len(names) > 1:
        raise SemkpError("the checkpoints have different keypoint schemas; compare them "
                         "separately", preds[1].path)
    return preds


def run(cfg, log=print) -> dict:
    """The `evaluate` mode: every fault with every checkpoint (see the module docstring)."""
    preds = _predictors(cfg)
    opt = Options.from_config(cfg, preds[0].schema)
    paths, source = _scan_paths(cfg, preds[0], str(cfg.get("subset") or "test"))
    labels = list(cfg.get("labels") or [checkpoint_label(p.path) for p in preds])
    if len(labels) != len(preds):
        raise SemkpError(f"labels: {len(labels)} label(s) for {len(preds)} checkpoint(s)")
    if len(set(labels)) != len(labels):  # two checkpoints of the same name: number them
        labels = [f"{i + 1}: {lab}" for i, lab in enumerate(labels)]
    if cfg.get("out") not in (None, ""):
        out = Path(str(cfg.out)).expanduser()
    elif len(preds) == 1:
        from semkp.inference.evaluate import default_out_dir
        out = default_out_dir(preds[0].path).parent / "robustness"
    else:
        out = Path("logs") / "robustness" / time.strftime("%Y-%m-%d_%H-%M-%S")
    return evaluate_checkpoints(preds, labels, paths, opt, out, source, log)


def calibrate(cfg, log=print) -> list[dict]:
    """The `calibrate` mode: each checkpoint's threshold from the validation scans (or
    `subset`, or `input=DIR`) under the faults, stored in the checkpoint."""
    out = []
    for pred in _predictors(cfg):
        opt = Options.from_config(cfg, pred.schema)
        subset = str(cfg.get("subset") or "val")
        paths, source = _scan_paths(cfg, pred, subset)
        cal = calibrate_predictor(pred, paths, opt, source, log)
        store_calibration(pred.path, cal)
        log(calibration_line(str(pred.path), cal))
        out.append(cal)
    return out


def main(cfg) -> int:
    """Hydra entry point body; returns the exit status."""
    err = lambda s: print(s, file=sys.stderr)
    t0 = time.perf_counter()
    try:
        mode = str(cfg.get("mode", "evaluate"))
        if mode == "calibrate":
            calibrate(cfg, log=print)
            return 0
        if mode != "evaluate":
            raise SemkpError(f"mode={mode}: expected evaluate or calibrate")
        res = run(cfg, log=err)
    except SemkpError as e:
        err(f"error: {e}")
        return 1
    print(res["markdown"])
    print(f"robustness: {res['n_scans']} scans, {len(res['checkpoints'])} checkpoint(s), "
          f"{time.perf_counter() - t0:.1f} s; results in {res['out']}")
    return 0


def cli_arguments(argv: Sequence[str]) -> list[str]:
    """Command-line sugar turned into Hydra overrides: a leading `calibrate` ->
    mode=calibrate; repeated ckpt=A ckpt=B -> ckpt=[A,B]; label=a [label=b] -> labels=[a,b]
    (as semkp.transfer takes them); faults=a,b -> faults=[a,b] (Hydra would read a comma
    list as a sweep)."""
    args = list(argv)
    if args and args[0] in ("calibrate", "evaluate"):
        args = [f"mode={args[0]}"] + args[1:]
    args = _gather(args, "ckpt", "ckpt", at_least=2)   # one ckpt= stays a plain value
    args = _gather(args, "label", "labels", at_least=1)
    return [f"faults=[{a.split('=', 1)[1]}]" if a.startswith("faults=") and "," in a
            and "[" not in a else a for a in args]


def _gather(args: list[str], key: str, target: str, at_least: int) -> list[str]:
    """Every `key=v` of args, when there are at least `at_least` of them, as one quoted
    Hydra list `target=['v1','v2',...]` at the first one's place; else args as they are."""
    values = [a.split("=", 1)[1] for a in args if a.startswith(f"{key}=")]
    if len(values) < at_least:
        return args
    quote = lambda c: "'" + c.replace("\\", "\\\\").replace("'", "\\'") + "'"
    first = next(i for i, a in enumerate(args) if a.startswith(f"{key}="))
    args = [a for a in args if not a.startswith(f"{key}=")]
    args.insert(first, f"{target}=[{','.join(quote(v) for v in values)}]")
    return args


# ----------------------------------------------------------------------------- training
def after_training(cfg, trainer, datamodule) -> dict[str, float]:
    """Called at the end of `semkp.train.train` when the config has a `robustness` node
    (experiment=robustness): calibrate the tested checkpoint's low-confidence threshold on
    the validation scans under the faults and store it in that checkpoint (and in
    last.ckpt when it holds the same weights), then run every fault on the test cohort
    into RUN/robustness/. fast_dev_run saves no checkpoint: the weights in memory are
    saved to checkpoints/fast_dev_run.ckpt first, and one scan of each set is used (a
    run without a checkpoint callback: checkpoints/robustness_weights.ckpt, every scan).
    The node's `device` (auto: cuda when available) runs the faulted scans.
    Returns metrics for status.json: robustness/low_confidence and, per fault and
    severity, the affected keypoints' RMSE (cm; all keypoints' where none is affected)."""
    node = cfg.get("robustness")
    if not node or not (node.get("calibrate", True) or node.get("evaluate", True)):
        return {}
    from omegaconf import OmegaConf
    output_dir = Path(cfg.paths.output_dir)
    fast = bool(cfg.trainer.get("fast_dev_run"))
    from semkp.callbacks import find_callback
    cb = find_callback(trainer)
    ckpt_path = getattr(cb, "best_model_path", "") if cb is not None else ""
    if fast or not ckpt_path:  # no checkpoint of the tested weights on disk: save them
        name = "fast_dev_run.ckpt" if fast else "robustness_weights.ckpt"
        ckpt_path = str(output_dir / "checkpoints" / name)
        trainer.save_checkpoint(ckpt_path)  # on every rank (a collective call); rank 0 writes
    if trainer.global_rank != 0:
        return {}
    plain = OmegaConf.to_container(node, resolve=True)
    if fast:
        plain["limit"] = 1
    dm = datamodule
    device = str(plain.get("device") or "auto")  # auto: the GPU a GPU run trained on
    pred = load_model(ckpt_path, device)
    opt = Options.from_config({**plain, "progress": False}, pred.schema)
    label = f"{_choice(cfg, 'backbone')} aug={_choice(cfg, 'aug')}"
    metrics: dict[str, float] = {}
    if node.get("calibrate", True):
        val = list(dm.files.get("val", []))
        if val:
            cal = calibrate_predictor(pred, val, opt, "validation scans")
            targets = [Path(ckpt_path)]
            last = output_dir / "checkpoints" / "last.ckpt"
            if last.is_file() and last != Path(ckpt_path) and _same_step(last, ckpt_path):
                targets.append(last)
            for t in targets:
                store_calibration(t, cal)
            print(calibration_line(str(ckpt_path), cal), file=sys.stderr)
            if cal["threshold"] is not None:
                metrics["robustness/low_confidence"] = float(cal["threshold"])
            pred = load_model(ckpt_path, device)
        else:
            print("robustness: no validation scans: the threshold is not calibrated", file=sys.stderr)
    if node.get("evaluate", True):
        res = evaluate_checkpoints([pred], [label], list(dm.files["test"]), opt,
                                   output_dir / "robustness", "test cohort",
                                   log=lambda s: print(s, file=sys.stderr))
        for row in res["checkpoints"][0]["rows"]:
            key = f"robustness/{row['fault']}/{row['severity']}".replace(" ", "_")
            value = row["rmse_affected_cm"] if row["affected"] else row["rmse_all_cm"]
            if value is not None and math.isfinite(value):
                metrics[key] = float(value)
    return metrics


def _choice(cfg, group: str) -> str:
    """A config group's choice (backbone, aug) of the running Hydra job; without one (a
    config composed in a test) the backbone's class, or the conf/aug file the enabled
    parts match (_aug_name)."""
    try:
        from hydra.core.hydra_config import HydraConfig
        if HydraConfig.initialized():
            return str(HydraConfig.get().runtime.choices.get(group))
    except Exception:  # pragma: no cover
        pass
    node = cfg.get(group) or {}
    if group == "aug":
        return _aug_name({k for k, v in node.items() if isinstance(v, Mapping) and v.get("enabled")})
    return str(node.get("_target_", group)).split(".")[-1]


def _aug_name(on: set[str]) -> str:
    """The conf/aug file whose parts are the enabled ones: none, a single part's file,
    all (the paper's six), all_cloud_end, all_occlusion; otherwise the parts joined by +
    in their drawing order."""
    from semkp.augment.params import ALL_PARTS, CLOUD_END, OCCLUSION, PARTS
    named = {frozenset(): "none", frozenset(PARTS): "all",
             frozenset(PARTS + CLOUD_END): "all_cloud_end", frozenset(PARTS + OCCLUSION): "all_occlusion"}
    if frozenset(on) in named:
        return named[frozenset(on)]
    return "+".join(p for p in ALL_PARTS if p in on)


def _same_step(a: Path, b: str | Path) -> bool:
    import torch
    try:
        load = lambda p: torch.load(p, map_location="cpu", weights_only=True, mmap=True)
        return int(load(a)["global_step"]) == int(load(b)["global_step"])
    except Exception:
        return False

