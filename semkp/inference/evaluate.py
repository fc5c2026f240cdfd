"""`python -m semkp.inference.evaluate ckpt=PATH [data=synthetic|folder ...] [input=DIR]`: how good
is a trained model, and does its confidence say when it is wrong.

Scans: the DataModule's `subset` (test by default: the test cohort of conf/data/*,
built with the checkpoint's keypoint schema and target), or every npz of `input=DIR`
(DIR/preprocessed_data/*.npz or DIR/*.npz). Each scan goes through the model as in
`semkp.inference.predict` (subsampled to the model's n_points if larger). Manual keypoints are
the scan's keypoint vertices, as in training's `test/kp_rmse`.

Numbers (errors in cm, Euclidean, predicted vs manual keypoint):
  RMSE_j  = sqrt(mean over scans of e_sj^2);  RMSE = sqrt(mean over scans and keypoints)
  PCK@r   = share of (scan, keypoint) pairs with e <= r, for r in pck_cm (2, 5, 10 cm)
  heat MSE = mean over scans of the scan's mean over points and keypoints of
             (predicted - target heat)^2 (the training loss, per scan)
  uncertainty: Spearman rank correlation between confidence (peak predicted heat) and
             error over all (scan, keypoint) pairs; negative = confidence is informative.
             AUROC of 1 - confidence for "error > 10 cm" (semkp.uncertainty.auroc), and
             the low-confidence flag (confidence < threshold: the checkpoint's calibrated
             threshold unless low_confidence= is given, else 0.6): the share of keypoints
             flagged, and of the keypoints with error > 10 cm, the share flagged.
  scan flags: with a keypoint shape model in the checkpoint (semkp.shape), the AUROC of
             the decoded configuration's plausibility (its energy under the shape
             decoder) as a flag of scans with RMSE > 10 cm, beside those of its d2 under
             the shape model alone and of the lowest peak heat.
Every keypoint extraction (argmax, refined, and shape when the checkpoint carries a
shape model) is measured on every run; `method` (auto: shape if there is one, else
refined) picks the one the main table, the per-scan ranking and the pictures use.

`ckpt=pretrained` evaluates the model bundled with semkp (semkp.pretrained).
Written to `out` (default: RUN/evaluation for RUN/checkpoints/X.ckpt, and
./evaluation_pretrained for the bundled model): metrics.json,
metrics.md (also printed), per_scan.csv, error_vs_confidence.png and three-view renders
of the best and worst scans (best_K_NAME.png, worst_K_NAME.png; manual vs predicted).
"""
from __future__ import annotations

import json
import math
import sys
import time
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from semkp import io
from semkp.errors import SemkpError
from semkp.inference.keypoints import DEFAULT_RADIUS, METHOD_CHOICES, METHODS, confidence, extract_keypoints
from semkp.inference.predictor import (Predictor, input_rows, load_model, low_confidence_of, model_line,
                             parse_low_confidence)
from semkp.inference.uncertainty import BAD_ERROR_CM, auroc

DEFAULT_PCK_CM = (2.0, 5.0, 10.0)
#: A scan whose keypoint RMSE exceeds this (cm) is one a reviewer must see (scan_flags).
BAD_SCAN_CM = 10.0


# ----------------------------------------------------------------------------- numbers
def methods_of(decoder=None) -> tuple[str, ...]:
    """The extractions evaluate measures: argmax, refined, and shape when the checkpoint
    carries a shape decoder."""
    return tuple(m for m in METHODS if m != "shape" or decoder is not None)


@torch.inference_mode()
def scan_metrics(heat: torch.Tensor, points: torch.Tensor, target: torch.Tensor,
                 keypoints: torch.Tensor, radius: float = DEFAULT_RADIUS, decoder=None,
                 camera=None) -> dict:
    """One scan's raw numbers. heat, target (n, m); points (n, 3) m; keypoints (m, 3) m;
    decoder: the checkpoint's semkp.shape.ShapeDecoder or None; camera (n,): each point's
    camera id, for the decoder's missing-camera reading (None: none).

    Returns errors {method: (m,) cm} and predicted {method: (m, 3) m} for every method of
    methods_of(decoder), confidence (m,), heat_mse (the scan's mean squared heat error),
    and with a decoder plausibility (the decoded configuration's energy), shape_d2 (its
    d2 under the shape model) and placed (m,).
    """
    h, p = heat[None].float(), points[None].float()
    out = {"errors": {}, "predicted": {}}
    for method in methods_of(decoder):
        if method == "shape":
            d = decoder.decode(h, p, radius, None if camera is None else np.asarray(camera)[None])[0]
            kp = torch.from_numpy(d.keypoints).to(p)
            out["plausibility"], out["shape_d2"], out["placed"] = float(d.energy), float(d.d2), d.placed
        else:
            kp = extract_keypoints(h, p, method, radius)[0]
        out["predicted"][method] = kp.cpu().numpy()
        out["errors"][method] = ((kp.float() - keypoints.float()).norm(dim=-1).double() * 100.0).cpu().numpy()
    out["confidence"] = confidence(h)[0].double().cpu().numpy()
    out["heat_mse"] = float((heat.double() - target.double()).square().mean())
    return out


def item_metrics(predictor: Predictor, item: dict, rows: np.ndarray, radius: float = DEFAULT_RADIUS) -> dict:
    """scan_metrics of one dataset item (semkp.data.ScanDataset) on its input rows `rows`
    (input_rows), the network run as predict runs it. The transfer benchmark scores its
    collections through this too."""
    dev = predictor.device
    pts = torch.from_numpy(item["points"][rows]).to(dev)
    heat = predictor.heat(pts[None])[0]
    return scan_metrics(heat, pts, torch.from_numpy(item["target"][rows]).to(dev),
                        torch.from_numpy(item["keypoints"]).to(dev), radius, predictor.decoder,
                        _item_camera(item, rows))


def _item_camera(item: dict, rows: np.ndarray) -> np.ndarray | None:
    """The camera ids (k,) of a dataset item's input rows, None when it has none."""
    cam = item.get("camera")
    return None if cam is None else np.asarray(cam)[rows]


def scan_flags(per_scan_rmse: np.ndarray, conf: np.ndarray, plausibility: np.ndarray | None,
               limit_cm: float = BAD_SCAN_CM, shape_d2: np.ndarray | None = None) -> dict:
    """How well a per-scan score flags scans with RMSE > limit_cm: AUROC of the
    plausibility (the decoded configuration's energy; higher = flagged), of its d2 under
    the shape model alone (shape_d2, when given) and of the lowest peak heat (1 - min
    confidence over the keypoints). per_scan_rmse (S,) cm, conf (S, m)."""
    bad = np.asarray(per_scan_rmse) > limit_cm
    out = {"limit_cm": float(limit_cm), "n_scans": int(bad.size), "n_bad": int(bad.sum()),
           "auroc_peak_heat": auroc(1.0 - np.asarray(conf).min(1), bad)}
    if plausibility is not None:
        out["auroc_plausibility"] = auroc(np.asarray(plausibility, np.float64), bad)
    if shape_d2 is not None:
        out["auroc_shape_d2"] = auroc(np.asarray(shape_d2, np.float64), bad)
    return out


def scan_flags_line(flags: dict, where: str = "", noun: str = "Scans") -> str:
    """scan_flags' numbers in one sentence of a report (`where`: e.g. " over the ...";
    `noun`: what was flagged, e.g. "Inputs" for robustness's clean and faulted inputs)."""
    f = lambda v: "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3f}"
    line = (f"{noun} with RMSE > {flags['limit_cm']:g} cm{where}: {flags['n_bad']} of "
            f"{flags['n_scans']}; AUROC as their flag: lowest peak heat {f(flags['auroc_peak_heat'])}")
    if "auroc_plausibility" in flags:
        line += f", plausibility (decoder energy) {f(flags['auroc_plausibility'])}"
    if "auroc_shape_d2" in flags:
        line += f", shape d2 alone {f(flags['auroc_shape_d2'])}"
    return line + "."


def spearman(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(rho, p-value) of scipy.stats.spearmanr; (nan, nan) when undefined (constant or
    fewer than 3 values)."""
    from scipy.stats import spearmanr
    x, y = np.ravel(x), np.ravel(y)
    if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return math.nan, math.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = spearmanr(x, y)
    return float(r.statistic if hasattr(r, "statistic") else r[0]), float(r.pvalue)


def summarize(errors_cm: np.ndarray, conf: np.ndarray, heat_mse: np.ndarray,
              names: Sequence[str], pck_cm: Sequence[float] = DEFAULT_PCK_CM,
              threshold: float | None = None) -> dict:
    """errors_cm, conf (S, m); heat_mse (S,) -> the numbers of the module docstring:
    {overall: {rmse_cm, pck<r>, heat_mse, mean_confidence}, per_keypoint: {name: {...}},
    uncertainty: {spearman_rho, p_value, pairs, per_keypoint: {name: rho}, auroc_bad,
    and with a threshold: low_confidence_threshold, flagged_share, bad_flagged_share}}."""
    e = np.asarray(errors_cm, dtype=np.float64)
    c = np.asarray(conf, dtype=np.float64)
    pck = lambda a, r: float((a <= r).mean()) if a.size else math.nan
    key = lambda r: f"pck{float(r):g}"
    overall = {"rmse_cm": float(np.sqrt(np.mean(e ** 2))) if e.size else math.nan}
    overall.update({key(r): pck(e, r) for r in pck_cm})
    overall["heat_mse"] = float(np.mean(heat_mse)) if len(heat_mse) else math.nan
    overall["mean_confidence"] = float(c.mean()) if c.size else math.nan
    per_kp = {}
    for j, name in enumerate(names):
        d = {"rmse_cm": float(np.sqrt(np.mean(e[:, j] ** 2))) if e.size else math.nan}
        d.update({key(r): pck(e[:, j], r) for r in pck_cm})
        d["mean_confidence"] = float(c[:, j].mean()) if c.size else math.nan
        per_kp[name] = d
    rho, p = spearman(c, e)
    unc = {"spearman_rho": rho, "p_value": p, "pairs": int(e.size),
           "per_keypoint": {n: spearman(c[:, j], e[:, j])[0] for j, n in enumerate(names)},
           "auroc_bad": auroc(1.0 - c, e > BAD_ERROR_CM) if e.size else math.nan}
    if threshold is not None:
        bad = e > BAD_ERROR_CM
        unc.update(low_confidence_threshold=float(threshold),
                   flagged_share=float((c < threshold).mean()) if c.size else math.nan,
                   bad_flagged_share=float((c[bad] < threshold).mean()) if bad.any() else math.nan)
    return {"overall": overall, "per_keypoint": per_kp, "uncertainty": unc}


def markdown(summary: dict, extraction: dict, method: str, pck_cm: Sequence[float],
             n_scans: int, title: str) -> str:
    """The markdown report: per-keypoint table, extraction comparison, uncertainty."""
    f = lambda v, d=2: "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{d}f}"
    pk = [f"pck{float(r):g}" for r in pck_cm]
    head = ["keypoint", "RMSE [cm]", *[f"PCK@{float(r):g} cm" for r in pck_cm], "mean confidence"]
    rows = [[n, f(d["rmse_cm"]), *[f(d[k], 3) for k in pk], f(d["mean_confidence"], 3)]
            for n, d in summary["per_keypoint"].items()]
    o = summary["overall"]
    rows.append(["**all**", f(o["rmse_cm"]), *[f(o[k], 3) for k in pk], f(o["mean_confidence"], 3)])
    line = lambda r: "| " + " | ".join(str(v) for v in r) + " |"
    out = [f"# {title}", "", f"{n_scans} scans, keypoints by `{method}`; heat-map MSE "
           f"{f(o['heat_mse'], 5)}.", "", line(head), "|" + "---|" * len(head), *map(line, rows), ""]
    out += ["## Keypoint extraction", "", line(["method", "RMSE [cm]", *head[2:-1]]),
            "|" + "---|" * (len(pk) + 2)]
    for name, d in extraction.items():
        out.append(line([name, f(d["rmse_cm"]), *[f(d[k], 3) for k in pk]]))
    u = summary["uncertainty"]
    out += ["", "## Uncertainty", "",
            f"Spearman rank correlation between confidence and error over {u['pairs']} "
            f"keypoints: rho = {f(u['spearman_rho'], 3)} (p = {f(u['p_value'], 4)}); negative "
            "means a lower peak heat goes with a larger error. Per keypoint: "
            + ", ".join(f"{n} {f(r, 2)}" for n, r in u["per_keypoint"].items()) + ".", "",
            f"AUROC of 1 - confidence for \"error > {BAD_ERROR_CM:g} cm\": "
            f"{f(u.get('auroc_bad', math.nan), 3)} (0.5: no better than chance)."]
    if "low_confidence_threshold" in u:
        out += ["", f"Low-confidence flag (confidence < {u['low_confidence_threshold']:.3f}, "
                f"{u.get('low_confidence_source', 'given')}): {f(u['flagged_share'], 3)} of the "
                f"keypoints flagged; of those with error > {BAD_ERROR_CM:g} cm, "
                f"{f(u['bad_flagged_share'], 3)} flagged."]
    if summary.get("scan_flags"):
        out += ["", scan_flags_line(summary["scan_flags"])]
    out.append("")
    return "\n".join(out)


# ----------------------------------------------------------------------------- data
def _scans_from_config(cfg, predictor: Predictor, subset: str):
    """The ScanDataset of `subset` from the configured DataModule, built with the
    checkpoint's schema and target (not the config's)."""
    from semkp.data import datamodule_for_checkpoint
    dm = datamodule_for_checkpoint(cfg.data, predictor.meta)
    if subset not in dm.datasets:
        raise SemkpError(f"subset={subset}: expected train, val or test")
    return dm.datasets[subset]


def _scans_from_folder(folder, predictor: Predictor):
    from semkp.data import ScanDataset, check_keypoint_count, find_scans
    files = find_scans(folder)
    check_keypoint_count(files, predictor.schema.m)
    return ScanDataset(files, target=predictor.meta.get("target") or {}, schema=predictor.schema)


def _json_safe(obj):
    """NaN (an undefined correlation, an empty PCK) -> null, so the file is strict JSON."""
    if isinstance(obj, float):
        return None if math.isnan(obj) else obj
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


def default_out_dir(ckpt: Path) -> Path:
    """RUN/evaluation for RUN/checkpoints/X.ckpt; ./evaluation_pretrained for the bundled
    model (never inside the installed package)."""
    from semkp import pretrained
    if pretrained.is_bundled(ckpt):
        return Path.cwd() / "evaluation_pretrained"
    ckpt = Path(ckpt).expanduser()
    run = ckpt.parent.parent if ckpt.parent.name == "checkpoints" else ckpt.parent
    return run / "evaluation"


# ----------------------------------------------------------------------------- run
#: evaluate_dataset's options; their defaults are conf/evaluate.yaml's.
OPTIONS = ("method", "radius", "pck_cm", "n_render", "seed", "progress", "low_confidence")


def evaluate_dataset(predictor: Predictor, dataset, out_dir: Path, title: str = "evaluation",
                     log=print, **options) -> dict:
    """Evaluate every scan of `dataset` (a semkp.data.ScanDataset without augmentation)
    and write the outputs of the module docstring; returns metrics.json's dict.
    `options`: any of OPTIONS; the others take conf/evaluate.yaml's values.
    low_confidence None: the checkpoint's calibrated threshold, else 0.6."""
    from semkp.cli import conf_values
    unknown = sorted(set(options) - set(OPTIONS))
    if unknown:
        raise SemkpError(f"evaluate: unknown option {unknown[0]}; expected one of {', '.join(OPTIONS)}")
    values = conf_values("evaluate")
    o = {**{k: values[k] for k in OPTIONS}, **options}
    method, radius, pck_cm = str(o["method"]), float(o["radius"]), tuple(float(r) for r in o["pck_cm"])
    n_render, seed, progress, low_confidence = int(o["n_render"]), int(o["seed"]), bool(o["progress"]), o["low_confidence"]
    from tqdm import tqdm
    from semkp import viz
    if method not in METHOD_CHOICES:
        raise SemkpError(f"method={method}: expected one of {', '.join(METHOD_CHOICES)}")
    method = predictor.method_of(method)
    methods = methods_of(predictor.decoder)
    names = list(predictor.schema.names)
    dev = predictor.device
    threshold, source = low_confidence_of(predictor.meta, low_confidence)
    rows, failed = [], []
    for i in tqdm(range(len(dataset)), desc="evaluate", unit="scan", file=sys.stderr,
                  disable=not progress):
        path = dataset.files[i]
        try:
            item = dataset[i]
            sel = input_rows(item["points"].shape[0], item["name"], predictor.n_points,
                             predictor.min_points, seed, path)
        except SemkpError as e:
            failed.append(str(e))
            log(f"FAILED {e if e.path else f'{path}: {e}'}")
            continue
        r = item_metrics(predictor, item, sel, radius)
        r["name"], r["index"] = item["name"], i
        rows.append(r)
    if not rows:
        raise SemkpError(f"no scan could be evaluated ({len(failed)} failed)")
    conf = np.stack([r["confidence"] for r in rows])
    mse = np.array([r["heat_mse"] for r in rows])
    errs = {m_: np.stack([r["errors"][m_] for r in rows]) for m_ in methods}
    summary = summarize(errs[method], conf, mse, names, pck_cm, threshold)
    summary["uncertainty"]["low_confidence_source"] = source
    extraction = {m_: summarize(errs[m_], conf, mse, names, pck_cm)["overall"] for m_ in methods}
    per_scan_rmse = np.sqrt(np.mean(errs[method] ** 2, axis=1))
    has = predictor.decoder is not None
    plaus = np.array([r["plausibility"] for r in rows]) if has else None
    d2 = np.array([r["shape_d2"] for r in rows]) if has else None
    order = np.argsort(per_scan_rmse, kind="stable")
    k = max(0, min(int(n_render), len(rows)))
    best, worst = order[:k].tolist(), order[::-1][:k].tolist()
    result = {
        "checkpoint": str(predictor.path), "title": title, "n_scans": len(rows),
        "failed": failed, "method": method, "radius_m": float(radius),
        "shape_refine_m2": predictor.shape_refine, "heat_fit_m": predictor.heat_fit,
        "heat_fit_peak": predictor.heat_fit_peak, "heat_fit_share": predictor.heat_fit_share,
        "missing_cameras": predictor.missing_cameras,
        "pck_cm": [float(r) for r in pck_cm], **summary, "extraction": extraction,
        "best": [rows[i]["name"] for i in best], "worst": [rows[i]["name"] for i in worst],
        "scan_flags": scan_flags(per_scan_rmse, conf, plaus, shape_d2=d2),
    }
    md = markdown({**summary, "scan_flags": result["scan_flags"]}, extraction, method, pck_cm,
                  len(rows), title)

    # Pictures first (in memory), then every file; each file is atomic.
    pictures = {"error_vs_confidence.png": viz.figure_png(viz.error_confidence_figure(
        conf, errs[method], names,
        f"{title}: Spearman rho = {summary['uncertainty']['spearman_rho']:.3f} "
        f"({len(rows)} scans x {len(names)} keypoints)"))}
    for tag, picks in (("best", best), ("worst", worst)):
        for rank, i in enumerate(picks, 1):
            r = rows[i]
            item = dataset[r["index"]]
            sel = input_rows(item["points"].shape[0], item["name"], predictor.n_points,
                             predictor.min_points, seed)
            pts = item["points"][sel]
            heat = predictor.heat(torch.from_numpy(pts)[None].to(dev))[0].float().cpu().numpy()
            fig = viz.prediction_figure(
                pts, heat, r["predicted"][method], names, manual=item["keypoints"],
                confidence=r["confidence"],
                title=f"{tag} {rank}: {r['name']}, RMSE {per_scan_rmse[i]:.1f} cm "
                      f"(circles: predicted by {method}, crosses: manual)")
            pictures[f"{tag}_{rank}_{r['name']}.png"] = viz.figure_png(fig)
    out_dir.mkdir(parents=True, exist_ok=True)
    with io.atomic_path(out_dir / "metrics.json") as t:
        t.write_text(json.dumps(_json_safe(result), indent=2, allow_nan=False) + "\n")
    with io.atomic_path(out_dir / "metrics.md") as t:
        t.write_text(md)
    header = ["scan", "heat_mse", "rmse_cm"] + [f"{m_}_err_cm_{n}" for m_ in methods for n in names] \
        + [f"confidence_{n}" for n in names] + (["plausibility", "shape_d2"] if plaus is not None else [])
    lines = [",".join(header)]
    for i, r in enumerate(rows):
        vals = [r["name"], f"{r['heat_mse']:.6g}", f"{per_scan_rmse[i]:.4f}"]
        vals += [f"{v:.4f}" for m_ in methods for v in r["errors"][m_]]
        vals += [f"{v:.4f}" for v in r["confidence"]]
        vals += [f"{plaus[i]:.4f}", f"{d2[i]:.4f}"] if plaus is not None else []
        lines.append(",".join(vals))
    with io.atomic_path(out_dir / "per_scan.csv") as t:
        t.write_text("\n".join(lines) + "\n")
    for name, data in pictures.items():
        with io.atomic_path(out_dir / name) as t:
            t.write_bytes(data)
    result["markdown"] = md
    return result


def evaluate(cfg) -> dict:
    """Load the checkpoint, gather the scans (config or `input`), evaluate; see
    `evaluate_dataset`. Raises SemkpError on bad input."""
    if cfg.get("ckpt") in (None, "", "???"):
        raise SemkpError("evaluate needs ckpt=PATH (a checkpoint written by semkp.train) or "
                         "ckpt=pretrained (the bundled model)")
    method, radius = str(cfg.method), float(cfg.radius)
    if method not in METHOD_CHOICES:
        raise SemkpError(f"method={method}: expected one of {', '.join(METHOD_CHOICES)}")
    if not radius > 0:
        raise SemkpError(f"radius={radius}: expected a positive number of metres")
    predictor = load_model(cfg.ckpt, cfg.device, cfg.get("min_points"), mirror=bool(cfg.get("mirror", True)))
    predictor.set_decoder_overrides(cfg.get("shape_refine"), cfg.get("heat_fit"), cfg.get("missing_cameras"))
    print(model_line(predictor), file=sys.stderr)
    low = parse_low_confidence(cfg.get("low_confidence"))
    if cfg.get("input") not in (None, ""):
        dataset, what = _scans_from_folder(cfg.input, predictor), str(cfg.input)
    else:
        subset = str(cfg.subset)
        dataset = _scans_from_config(cfg, predictor, subset)
        what = f"{cfg.data.source.kind} data, {subset} set"
    out = Path(cfg.out).expanduser() if cfg.get("out") not in (None, "") else default_out_dir(predictor.path)
    return evaluate_dataset(predictor, dataset, out, method=method, radius=radius,
                            pck_cm=tuple(float(r) for r in cfg.pck_cm),
                            n_render=int(cfg.n_render), seed=int(cfg.seed),
                            progress=bool(cfg.progress),
                            title=f"{Path(str(cfg.ckpt)).name} on {what}",
                            log=lambda s: print(s, file=sys.stderr),
                            low_confidence=low) | {"out": str(out)}


def main(cfg) -> int:
    """Hydra entry point body; returns the exit status."""
    t0 = time.perf_counter()
    try:
        result = evaluate(cfg)
    except SemkpError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(result["markdown"])
    print(f"evaluate: {result['n_scans']} scans, {len(result['failed'])} failed, "
          f"{time.perf_counter() - t0:.1f} s; results in {result['out']}")
    return 1 if result["failed"] else 0


if __name__ == "__main__":
    from semkp.cli import hydra_entry
    hydra_entry("evaluate", main)
