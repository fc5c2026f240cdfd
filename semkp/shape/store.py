"""Putting a shape decoder into an existing checkpoint (`python -m semkp.shape`).

A Lightning checkpoint of semkp.train gets meta `shape_decoder` (and `shape_decoder_fit`,
how it was chosen) rewritten in place, atomically. The bundled model is rewritten only
with bundle=true: its weights are unchanged, its meta gains the decoder, and
provenance.json records the new file's sha256 and size and how the decoder was fitted.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Callable

import torch

from semkp import io
from semkp.errors import SemkpError
from semkp.shape.cameras import MISSING_WEIGHT


def fit_checkpoint(cfg, log: Callable = print) -> str:
    """Fit and store as conf/shape.yaml says; returns the line the CLI prints."""
    from semkp import pretrained
    from semkp.data import datamodule_for_checkpoint
    from semkp.inference import load_model, update_checkpoint_meta
    from semkp.shape.settings import DecoderSettings
    from semkp.shape.fit import (BUILD_SIGMA, WEIGHTS, check_hit_first, check_weight, configurations_of,
                                 fit_decoder, read_annotation_folder, without_held_out)
    from semkp.shape.model import check_build_sigma

    mirror = bool(cfg.get("mirror", True))
    build_sigma = check_build_sigma(cfg.get("build_sigma", BUILD_SIGMA))   # refused before any work
    base = DecoderSettings(heat_fit_peak=str(cfg.get("fit_peak", "local"))).check()   # so is this
    weights = WEIGHTS if cfg.get("weight") in (None, "", "null") else (check_weight(cfg.get("weight")),)
    after_fit, hit_first = bool(cfg.get("refine_after_fit", True)), bool(cfg.get("refine_hit_first", True))
    check_hit_first(after_fit, hit_first)   # so is this
    predictor = load_model(cfg.ckpt, cfg.get("device", "cpu"), mirror=mirror)
    bundled = pretrained.is_bundled(predictor.path)
    if bundled and not cfg.get("bundle"):
        raise SemkpError("ckpt=pretrained: the bundled file is rewritten only with bundle=true "
                         "(it is the model installed with semkp)", predictor.path)
    dm = datamodule_for_checkpoint(cfg.data, predictor.meta)
    perm = predictor.schema.flip_permutation
    if not dm.files.get("val"):
        raise SemkpError("the data has no validation split to choose the decoder's weight on")
    if cfg.get("annotations") not in (None, ""):
        configs = read_annotation_folder(cfg.annotations, predictor.schema.m, log)
        configs, held = without_held_out(configs, configurations_of(dm.files["val"]))
        if held:
            log(f"shape model: left out {held} annotations of {cfg.annotations} that are the "
                f"validation scans' (the decoder's knobs are chosen on those scans)")
        source = str(cfg.annotations)
    else:
        configs = configurations_of(dm.files["train"])
        source = "training split"
    floor = cfg.get("floor")
    decoder, report = fit_decoder(predictor.net, configs, dm.eval_loader("val"), perm, predictor.device, base=base,
                                  floor=None if floor in (None, "", "null") else float(floor),
                                  mirror=mirror, refine=bool(cfg.get("refine", True)),
                                  refine_after_fit=after_fit, refine_hit_first=hit_first,
                                  build_sigma=build_sigma, heat_fit=bool(cfg.get("fit", True)),
                                  weights=weights, cameras=bool(cfg.get("cameras", True)))
    report["fitted_on"] = source
    model, settings = decoder.model, decoder.settings
    updates = {"shape_decoder": decoder.to_meta(), "shape_decoder_fit": report}
    if bundled:
        rewrite_bundle(predictor.path, updates, log)
    else:
        update_checkpoint_meta(predictor.path, updates)
    return (f"shape decoder: fitted on {model.n_fit} configurations ({source}); weight "
            f"{settings.weight:g}, missing heat {settings.missing_heat:g}, shape_refine "
            f"{settings.shape_refine:g} m^2{_weights(settings)}, heat_fit {settings.heat_fit:g} m ({settings.heat_fit_peak} peak{_share(settings)}), build_sigma {model.build_sigma:g}; "
            f"validation RMSE {report['val_rmse_cm']}, by shape_refine {report['val_rmse_cm_by_shape_refine']}, "
            f"by heat_fit {report['val_rmse_cm_by_heat_fit']}; floor {model.floor:.4f}; "
            f"{_cameras(settings)}; "
            f"written to {predictor.path}")


def _cameras(settings) -> str:
    """The missing-camera reading's table in a few words."""
    if settings.camera_ids is None:
        return "no camera table (the validation scans carry no camera ids, or cameras=false)"
    return f"camera table of {len(settings.camera_ids)} cameras"


def _share(settings) -> str:
    """', free share S' for the peak 'blend' (its chosen share), else ''."""
    return f", free share {settings.heat_fit_share:g}" if settings.heat_fit_peak == "blend" else ""


def rewrite_bundle(path: Path, updates: dict, log: Callable = print) -> None:
    """The bundled weights file with `updates` in its meta (weights untouched) and
    provenance.json's sha256 / bytes / shape_decoder entries to match, both atomically.
    Its recorded tiny-preset metrics (`tiny_metrics`, which a slow test reproduces) are
    computed again with the new decoder, on the new file before it replaces the old one."""
    import tempfile
    from semkp import pretrained
    from semkp.pretrained.export import tiny_metrics
    raw = torch.load(path, map_location="cpu", weights_only=True)
    if raw.get("format") != pretrained.FORMAT:
        raise SemkpError("not a bundled-weights file", path)
    raw["meta"].update(updates)
    prov_path = Path(pretrained.PROVENANCE)
    prov = json.loads(prov_path.read_text()) if prov_path.is_file() else {}
    with tempfile.TemporaryDirectory() as d:
        new = Path(d) / Path(path).name
        torch.save(raw, new)
        if prov.get("tiny_metrics"):
            prov["tiny_metrics"] = tiny_metrics(new, log=log)
        data = new.read_bytes()
    prov.update(sha256=hashlib.sha256(data).hexdigest(), bytes=len(data),
                shape_decoder=updates.get("shape_decoder_fit"))
    with io.atomic_path(path) as tmp:
        tmp.write_bytes(data)
    with io.atomic_path(prov_path) as tmp:
        tmp.write_text(json.dumps(prov, indent=1) + "\n")


def _weights(settings) -> str:
    """' (lost / hit keypoints weighted W / H)' where tau was chosen after the fit
    scaled them, else ''."""
    if settings.missing_weight == MISSING_WEIGHT and settings.missing_hit_weight == 1.0:
        return ""
    return f" (lost / hit keypoints weighted {settings.missing_weight:g} / {settings.missing_hit_weight:g})"
