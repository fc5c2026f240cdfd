"""`python -m semkp.robustness ckpt=A [ckpt=B ...] [faults=...] [input=DIR] [out=DIR]`:
what the rig's faults do to trained models, and whether their heat flags it.

    python -m semkp.robustness ckpt=RUN/checkpoints/last.ckpt            # the test cohort
    python -m semkp.robustness ckpt=A ckpt=B faults=drop_keypoint,kick out=DIR
    python -m semkp.robustness calibrate ckpt=RUN/checkpoints/last.ckpt  # validation scans

Every scan of the test cohort (the data config's `subset`, or the npz of `input=DIR`) is
run clean and under every fault and severity of conf/fault/default.yaml (semkp.faults:
exact definitions there), seeded by (seed, fault, scan). Errors are Euclidean,
in cm, against the clean scan's annotated keypoints. Per checkpoint, fault and severity:
  RMSE all            over every keypoint of every faulted input
  RMSE affected       over the affected keypoints (semkp.faults), and "clean": the same
                      (scan, keypoint) pairs without the fault
  PCK@r               share of all keypoints with error <= r (2, 5, 10 cm)
  heat affected       mean peak heat of the affected keypoints (and clean)
  flagged affected    share of the affected keypoints flagged low-confidence
                      (peak heat < the checkpoint's threshold, see below)
  AUROC               of 1 - peak heat for "error > 10 cm" over all keypoints
                      (0.5: the heat says nothing, 1: it ranks every bad one first)
With tta=K > 1 also the K-view answer (semkp.tta): its RMSE, the AUROC of its peak heat
and of its spread.

Written to `out` (default RUN/robustness for one checkpoint, logs/robustness/DATE_TIME
for several): robustness.md (also printed), robustness.json, instances.csv (one row per
faulted input and keypoint) and fault_<name>.png (affected RMSE and peak heat against
severity, one line per checkpoint). Everything is computed before anything is written.

`calibrate` chooses each checkpoint's low-confidence threshold on the VALIDATION scans
under the same faults (semkp.uncertainty.low_confidence_threshold: the peak heat below
which 90 % of the keypoints with error > 10 cm fall, pooled over every input and
keypoint) and stores it in the checkpoint (hyper_parameters.meta.low_confidence, with
the details in meta.low_confidence_calibration), rewriting the file atomically.
`semkp.predict` and `semkp.evaluate` then use it by default. Training with a
`robustness` config (experiment=robustness) does both at its end (`after_training`).
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from semkp import io
from semkp.errors import SemkpError
from semkp.faults import (FAULTS, Fault, FaultSettings, apply_fault, fault_list, fault_rng,
                          settings_from_config)
from semkp.keypoints import DEFAULT_RADIUS, METHODS
from semkp.predict import Predictor, input_rows, load_model, low_confidence_of
from semkp.scan import Scan
from semkp.uncertainty import BAD_ERROR_CM, FLAG_RECALL, auroc, low_confidence_threshold

CLEAN = Fault("clean", "-", None, 0)
DEFAULT_PCK_CM = (2.0, 5.0, 10.0)


# ----------------------------------------------------------------------------- settings
@dataclass
class Options:
    """How the faulted scans are scored (from conf/robustness.yaml or a training config's
    `robustness` node)."""
    faults: list[Fault]
    fault_settings: FaultSettings
    method: str = "refined"
    radius: float = DEFAULT_RADIUS
    pck_cm: tuple = DEFAULT_PCK_CM
    seed: int = 0
    tta: int = 1
    tta_fraction: float = 0.9
    tta_mirror: bool = True
    error_cm: float = BAD_ERROR_CM
    recall: float = FLAG_RECALL
    low_confidence: float | None = None
    limit: int | None = None
    progress: bool = True

    @classmethod
    def from_config(cls, node: Mapping, schema) -> "Options":
        from semkp.cameras import CameraLayout
        from semkp.predict import parse_low_confidence
        layout = CameraLayout.from_config(node["cameras"]) if node.get("cameras") else None
        method = str(node.get("method", "refined"))
        if method not in METHODS:
            raise SemkpError(f"method={method}: expected one of {', '.join(METHODS)}")
        radius = float(node.get("radius", DEFAULT_RADIUS))
        if not radius > 0:
            raise SemkpError(f"radius={radius}: expected a positive number of metres")
        tta = int(node.get("tta", 1))
        if tta < 1:
            raise SemkpError(f"tta={tta}: expected a number of views >= 1")
        cal = node.get("calibration") or {}
        if not 0 < float(cal.get("recall", FLAG_RECALL)) <= 1 or not float(cal.get("error_cm", 1)) > 0:
            raise SemkpError(f"calibration: recall must be in (0, 1] and error_cm positive, got "
                             f"{dict(cal)}")
        if tta > 1 and not 0 < float(node.get("tta_fraction", 0.9)) <= 1:
            raise SemkpError(f"tta_fraction={node.get('tta_fraction')}: expected a share in (0, 1]")
        limit = node.get("limit")
        if limit is not None and int(limit) < 1:
            raise SemkpError(f"limit={limit}: expected a positive number of scans or null")
        return cls(faults=fault_list(node.get("fault"), node.get("faults", "all")),
                   fault_settings=settings_from_config(node.get("fault"), layout, schema),
                   method=method, radius=radius,
                   pck_cm=tuple(float(r) for r in node.get("pck_cm", DEFAULT_PCK_CM)),
                   seed=int(node.get("seed", 0)), tta=tta,
                   tta_fraction=float(node.get("tta_fraction", 0.9)),
                   tta_mirror=bool(node.get("tta_mirror", True)),
                   error_cm=float(cal.get("error_cm", BAD_ERROR_CM)),
                   recall=float(cal.get("recall", FLAG_RECALL)),
                   low_confidence=parse_low_confidence(node.get("low_confidence")),
                   limit=None if limit is None else int(limit),
                   progress=bool(node.get("progress", True)))


# ----------------------------------------------------------------------------- running
@dataclass
class Record:
    """One faulted input scored by one checkpoint: (m,) arrays per keypoint."""
    fault: str
    severity: str
    level: int
    scan: str
    detail: str
    errors: np.ndarray          # cm, against the clean annotated keypoints
    confidence: np.ndarray      # peak heat
    affected: np.ndarray        # bool
    tta_errors: np.ndarray | None = None
    tta_confidence: np.ndarray | None = None
    spread: np.ndarray | None = None   # cm


def score_input(predictor: Predictor, scan: Scan, truth: np.ndarray, opt: Options,
                name: str) -> dict:
    """Predict one (faulted) scan as `semkp.predict` would (a larger scan subsampled to
    the model's n_points, seeded by name) and score it against truth (m, 3) metres.
    Returns errors (m,) cm, confidence (m,), and with tta > 1 tta_errors, tta_confidence,
    spread (m,) cm. SemkpError if the scan is too small for the model."""
    from semkp.tta import predict_views
    rows = input_rows(scan.n, name, predictor.n_points, predictor.min_points, opt.seed)
    pts = scan.points[rows]
    r = predict_views(predictor, pts, opt.tta, opt.tta_fraction, opt.tta_mirror, opt.seed,
                      name, opt.method, opt.radius)
    single = r["single"]
    err = lambda kp: np.linalg.norm(kp.astype(np.float64) - truth, axis=1) * 100.0
    out = {"errors": err(single["keypoints"]), "confidence": single["confidence"].astype(np.float64)}
    if opt.tta > 1:
        out.update(tta_errors=err(r["keypoints"]), tta_confidence=r["confidence"].astype(np.float64),
                   spread=r["spread"] * 100.0)
    return out


def run_faults(predictors: Sequence[Predictor], scan_paths: Sequence[Path], opt: Options,
               log=print) -> tuple[list[list[Record]], list[dict]]:
    """Every scan clean and under every fault, scored by every predictor: one list of
    Records per predictor (the clean input first for each scan), and per predictor the
    inputs it could not take (too few points left), {(fault, severity): {note: count}}.
    The faults' own notes (a skipped scan, absent cameras) go to opt.fault_settings.notes."""
    from tqdm import tqdm
    out: list[list[Record]] = [[] for _ in predictors]
    skipped: list[dict] = [{} for _ in predictors]
    st = opt.fault_settings
    paths = list(scan_paths)[:opt.limit] if opt.limit else list(scan_paths)
    if not paths:
        raise SemkpError("no scans to run the faults on")
    bar = tqdm(total=len(paths), desc="robustness", unit="scan", file=sys.stderr,
               disable=not opt.progress)
    for path in paths:
        scan = io.read_npz(path)
        if scan.m != st.schema.m:
            raise SemkpError(f"scan has {scan.m} keypoints, the checkpoint's schema has "
                             f"{st.schema.m}", path)
        truth = scan.keypoints.astype(np.float64)
        inputs = [(CLEAN, [None])]
        for fault in opt.faults:
            inputs.append((fault, apply_fault(scan, fault, fault_rng(opt.seed, fault, scan.name), st)))
        for fault, faulted in inputs:  # loop over faults and their inputs
            for f in faulted:
                x = scan if f is None else f.scan
                aff = np.zeros(scan.m, bool) if f is None else f.affected
                for i, pred in enumerate(predictors):
                    try:
                        s = score_input(pred, x, truth, opt, scan.name)
                    except SemkpError as e:
                        d = skipped[i].setdefault((fault.name, fault.severity), {})
                        d[f"skipped: {e.problem}"] = d.get(f"skipped: {e.problem}", 0) + 1
                        continue
                    out[i].append(Record(fault.name, fault.severity, fault.level, scan.name,
                                         "" if f is None else f.detail, s["errors"],
                                         s["confidence"], aff.copy(), s.get("tta_errors"),
                                         s.get("tta_confidence"), s.get("spread")))
        bar.update(1)
    bar.close()
    return out, skipped


# ----------------------------------------------------------------------------- numbers
def _nan(v) -> float:
    return float(v) if v is not None else math.nan


def summarize(records: Sequence[Record], threshold: float, pck_cm: Sequence[float] = DEFAULT_PCK_CM,
              error_cm: float = BAD_ERROR_CM, notes: Mapping | None = None) -> list[dict]:
    """One row per (fault, severity), in the order of the records (clean first): the
    numbers of the module docstring. NaN where a set is empty (no affected keypoint,
    or only one class for the AUROC)."""
    clean = {r.scan: r for r in records if r.fault == CLEAN.name}
    groups: dict[tuple, list[Record]] = {}
    for r in records:
        groups.setdefault((r.fault, r.severity), []).append(r)
    rows = []
    for (fault, severity), rs in groups.items():
        e = np.concatenate([r.errors for r in rs])
        c = np.concatenate([r.confidence for r in rs])
        a = np.concatenate([r.affected for r in rs])
        ce = np.concatenate([clean[r.scan].errors[r.affected] for r in rs if r.scan in clean])
        cc = np.concatenate([clean[r.scan].confidence[r.affected] for r in rs if r.scan in clean])
        rms = lambda v: float(np.sqrt(np.mean(v ** 2))) if v.size else math.nan
        mean = lambda v: float(np.mean(v)) if v.size else math.nan
        row = {"fault": fault, "severity": severity, "level": rs[0].level,
               "inputs": len(rs), "scans": len({r.scan for r in rs}),
               "keypoints": int(e.size), "affected": int(a.sum()),
               "rmse_all_cm": rms(e), "rmse_affected_cm": rms(e[a]),
               "rmse_affected_clean_cm": rms(ce),
               **{f"pck{float(p):g}": mean((e <= p).astype(float)) for p in pck_cm},
               "heat_affected": mean(c[a]), "heat_affected_clean": mean(cc),
               "flagged_affected": mean((c[a] < threshold).astype(float)),
               "flagged_all": mean((c < threshold).astype(float)),
               "auroc": auroc(1.0 - c, e > error_cm)}
        if rs[0].tta_errors is not None:
            te = np.concatenate([r.tta_errors for r in rs])
            tc = np.concatenate([r.tta_confidence for r in rs])
            sp = np.concatenate([r.spread for r in rs])
            row.update(tta_rmse_all_cm=rms(te), tta_rmse_affected_cm=rms(te[a]),
                       tta_auroc_heat=auroc(1.0 - tc, te > error_cm),
                       tta_auroc_spread=auroc(sp, te > error_cm))
        row["notes"] = dict((notes or {}).get((fault, severity), {}))
        rows.append(row)
    return rows


def goal_lines(rows: Sequence[dict], recall: float = FLAG_RECALL) -> list[str]:
    """How far the occluded keypoints (drop_keypoint) are from the issue's goal: error
    <= 1.5 x clean and >= 90 % flagged."""
    out = []
    for r in rows:
        if r["fault"] != "drop_keypoint" or not r["affected"]:
            continue
        ratio = r["rmse_affected_cm"] / r["rmse_affected_clean_cm"] if r["rmse_affected_clean_cm"] else math.nan
        ok = ratio <= 1.5 and r["flagged_affected"] >= recall
        out.append(f"drop_keypoint, {r['severity']}: occluded error {_f(r['rmse_affected_cm'], 1)} cm "
                   f"= {ratio:.2f} x clean {_f(r['rmse_affected_clean_cm'], 1)} cm (goal <= 1.5), "
                   f"{100 * r['flagged_affected']:.0f} % flagged (goal >= {100 * recall:.0f} %): "
                   f"{'met' if ok else 'not met'}")
    return out


def _f(v, d=2) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{d}f}"


def table(rows: Sequence[dict], pck_cm: Sequence[float] = DEFAULT_PCK_CM) -> str:
    """The markdown table of one checkpoint's rows."""
    p10 = f"pck{float(max(pck_cm)):g}" if pck_cm else None
    tta = any("tta_rmse_all_cm" in r for r in rows)
    head = ["fault", "severity", "inputs", "RMSE all [cm]", "RMSE affected [cm]", "(clean)",
            *([f"PCK@{float(max(pck_cm)):g} all"] if p10 else []), "heat affected", "(clean)",
            "flagged affected", "AUROC", *(["TTA RMSE all", "TTA RMSE affected", "TTA AUROC heat",
                                            "TTA AUROC spread"] if tta else []), "note"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        note = "; ".join(f"{k} ({v} input{'s' if v > 1 else ''})" for k, v in r["notes"].items())
        vals = [r["fault"], r["severity"], str(r["inputs"]), _f(r["rmse_all_cm"]),
                _f(r["rmse_affected_cm"]), _f(r["rmse_affected_clean_cm"]),
                *([_f(r[p10], 3)] if p10 else []), _f(r["heat_affected"], 3),
                _f(r["heat_affected_clean"], 3), _f(r["flagged_affected"], 3), _f(r["auroc"], 3)]
        if tta:
            vals += [_f(r.get("tta_rmse_all_cm")), _f(r.get("tta_rmse_affected_cm")),
                     _f(r.get("tta_auroc_heat"), 3), _f(r.get("tta_auroc_spread"), 3)]
        vals.append(note.replace("|", "\\|"))
        lines.append("| " + " | ".join(vals) + " |")
    return "\n".join(lines)


def render(results: Sequence[dict], opt: Options, source: str, n_scans: int) -> str:
    """robustness.md: one table per checkpoint, then a comparison when there are several."""
    out = ["# Robustness to faults of the rig", "",
           f"{n_scans} scans ({source}), keypoints by `{opt.method}`, seed {opt.seed}. Errors in "
           "cm against the annotated keypoints. *Affected*: the keypoints a fault aims at (camera "
           f"faults: those whose {100 * opt.fault_settings.radius:g} cm neighbourhood the faulted "
           f"cameras held >= {100 * opt.fault_settings.share:g} % of; drop_keypoint: the occluded "
           "one; recalibrated: all; strays and cut: the leg tops); *(clean)*: the same keypoints "
           "of the same scans without the fault. *Flagged*: peak heat below the checkpoint's "
           f"low-confidence threshold. *AUROC*: of 1 - peak heat for \"error > {opt.error_cm:g} "
           "cm\" over all keypoints (0.5: chance). Definitions: `semkp/faults.py`.", ""]
    for res in results:
        out += [f"## {res['label']}", "",
                f"`{res['checkpoint']}`; low-confidence threshold {res['threshold']:.3f} "
                f"({res['threshold_source']}).", "", table(res["rows"], opt.pck_cm), ""]
        goals = goal_lines(res["rows"], opt.recall)
        if goals:
            out += ["Goal (issue 13): " + "; ".join(goals) + ".", ""]
    if len(results) > 1:
        head = ["fault", "severity", *[f"{r['label']}: RMSE affected / flagged" for r in results]]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        keys = list(dict.fromkeys((row["fault"], row["severity"]) for r in results for row in r["rows"]))
        for key in keys:
            cells = []
            for r in results:
                row = next((x for x in r["rows"] if (x["fault"], x["severity"]) == key), None)
                cells.append("MISSING" if row is None else
                             f"{_f(row['rmse_affected_cm'] if row['affected'] else row['rmse_all_cm'])}"
                             f" / {_f(row['flagged_affected'], 2)}")
            lines.append("| " + " | ".join([*key, *cells]) + " |")
        out += ["## Comparison", "", "RMSE of the affected keypoints in cm (clean: of all "
                "keypoints) / share of them flagged.", "", *lines, ""]
    return "\n".join(out)


def fault_figure(results: Sequence[dict], fault: str):
    """Affected RMSE (left) and mean peak heat (right) against severity, one line per
    checkpoint; the clean value of each checkpoint dotted."""
    from semkp.viz import plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
    colors = plt.get_cmap("tab10").colors
    labels = []
    for i, res in enumerate(results):
        rows = sorted((r for r in res["rows"] if r["fault"] == fault), key=lambda r: r["level"])
        if not rows:
            continue
        labels = [r["severity"] for r in rows]
        x = np.arange(len(rows))
        col = colors[i % len(colors)]
        for ax, key, clean_key in ((axes[0], "rmse_affected_cm", "rmse_affected_clean_cm"),
                                   (axes[1], "heat_affected", "heat_affected_clean")):
            ax.plot(x, [r[key] for r in rows], "o-", color=col, label=res["label"])
            ax.plot(x, [r[clean_key] for r in rows], ":", color=col, lw=1)
        axes[1].axhline(res["threshold"], color=col, lw=0.8, ls="--")
    for ax, ylab in ((axes[0], "RMSE of the affected keypoints [cm]"),
                     (axes[1], "mean peak heat of the affected keypoints")):
        ax.set_xticks(np.arange(len(labels)), labels, fontsize=8)
        ax.set_xlabel("severity")
        ax.set_ylabel(ylab)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{fault}: solid under the fault, dotted the same keypoints clean; "
                 "dashed (right): low-confidence threshold", fontsize=9)
    return fig


def instances_csv(results: Sequence[dict], records: Sequence[Sequence[Record]], names) -> str:
    head = ["checkpoint", "fault", "severity", "scan", "detail", "keypoint", "affected",
            "error_cm", "confidence", "flagged"]
    tta = any(r.tta_errors is not None for rs in records for r in rs)
    if tta:
        head += ["tta_error_cm", "tta_confidence", "spread_cm"]
    lines = [",".join(head)]
    q = lambda s: '"' + str(s).replace('"', '""') + '"'
    for res, rs in zip(results, records):
        t = res["threshold"]
        for r in rs:
            for j, n in enumerate(names):  # loop over the m keypoints of one input
                v = [q(res["label"]), r.fault, q(r.severity), q(r.scan), q(r.detail), n,
                     str(int(r.affected[j])), f"{r.errors[j]:.4f}", f"{r.confidence[j]:.5f}",
                     str(int(r.confidence[j] < t))]
                if tta:
                    v += [f"{r.tta_errors[j]:.4f}", f"{r.tta_confidence[j]:.5f}", f"{r.spread[j]:.4f}"]
                lines.append(",".join(v))
    return "\n".join(lines) + "\n"


def _json_safe(obj):
    if isinstance(obj, float):
        return None if not math.isfinite(obj) else obj
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        return _json_safe(obj.item())
    return obj


# ----------------------------------------------------------------------------- evaluate
def checkpoint_label(path: Path) -> str:
    """RUN/STEM for RUN/checkpoints/STEM.ckpt, else the file's stem."""
    path = Path(path)
    run = path.parent.parent if path.parent.name == "checkpoints" else None
    return f"{run.name}/{path.stem}" if run is not None else path.stem


def evaluate_checkpoints(predictors: Sequence[Predictor], labels: Sequence[str],
                         scan_paths: Sequence[Path], opt: Options, out_dir: Path,
                         source: str, log=print) -> dict:
    """Run every fault with every predictor and write the outputs of the module
    docstring to out_dir; returns robustness.json's dict (+ "markdown")."""
    t0 = time.perf_counter()
    records, skipped = run_faults(predictors, scan_paths, opt, log)
    results = []
    for pred, label, rs, skips in zip(predictors, labels, records, skipped):
        thr, src = low_confidence_of(pred.meta, opt.low_confidence)
        notes = {k: dict(v) for k, v in opt.fault_settings.notes.items()}
        for k, v in skips.items():
            notes.setdefault(k, {}).update(v)
        results.append({"label": label, "checkpoint": str(pred.path), "threshold": thr,
                        "threshold_source": src,
                        "calibration": pred.meta.get("low_confidence_calibration"),
                        "rows": summarize(rs, thr, opt.pck_cm, opt.error_cm, notes)})
    n_scans = len({r.scan for rs in records for r in rs})
    md = render(results, opt, source, n_scans)
    names = list(opt.fault_settings.schema.names)
    # everything in memory first: a failure below leaves no half-written folder
    files = {"robustness.md": md.encode(),
             "instances.csv": instances_csv(results, records, names).encode()}
    from semkp.viz import figure_png
    for fault in dict.fromkeys(r.fault for rs in records for r in rs):
        if fault != CLEAN.name:
            files[f"fault_{fault}.png"] = figure_png(fault_figure(results, fault))
    summary = {"source": source, "n_scans": n_scans, "method": opt.method, "seed": opt.seed,
               "error_cm": opt.error_cm, "tta": opt.tta,
               "faults": [{"fault": f.name, "severity": f.severity, "level": f.level} for f in opt.faults],
               "affected": {"radius_m": opt.fault_settings.radius, "share": opt.fault_settings.share},
               "checkpoints": results, "seconds": round(time.perf_counter() - t0, 1)}
    files["robustness.json"] = (json.dumps(_json_safe(summary), indent=1, allow_nan=False) + "\n").encode()
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        with io.atomic_path(out_dir / name) as tmp:
            tmp.write_bytes(data)
    summary["markdown"] = md
    summary["out"] = str(out_dir)
    return summary


# ----------------------------------------------------------------------------- calibrate
def calibrate_predictor(predictor: Predictor, scan_paths: Sequence[Path], opt: Options,
                        what: str = "validation scans", log=print) -> dict:
    """The threshold rule (semkp.uncertainty.low_confidence_threshold) on every keypoint
    of every input (clean and faulted) of `scan_paths`; returns its dict plus what it
    was measured on (plain values, for the checkpoint's meta)."""
    (records,), _ = run_faults([predictor], scan_paths, opt, log)
    e = np.concatenate([r.errors for r in records])
    c = np.concatenate([r.confidence for r in records])
    res = low_confidence_threshold(c, e, opt.error_cm, opt.recall)
    res.update(scans=what, n_scans=len({r.scan for r in records}), n_inputs=len(records),
               faults=sorted({r.fault for r in records} - {CLEAN.name}, key=lambda f: (
                   FAULTS.index(f) if f in FAULTS else 99)),
               method=opt.method, seed=opt.seed,
               rule=f"peak heat below which {100 * opt.recall:g} % of the keypoints with "
                    f"error > {opt.error_cm:g} cm fall (pooled over clean and faulted inputs)")
    return res


def store_calibration(ckpt_path: str | Path, calibration: Mapping) -> None:
    """Write the calibrated threshold into a checkpoint's meta, atomically: meta
    `low_confidence` (the threshold; left out when there was none) and
    `low_confidence_calibration` (the details). The rest of the file is unchanged."""
    import torch
    from semkp.predict import read_checkpoint, resolve_checkpoint
    path = resolve_checkpoint(ckpt_path)
    ckpt = read_checkpoint(path)
    if ckpt.get("semkp_bundle"):  # e.g. ckpt=pretrained: the file inside the package
        raise SemkpError("a bundled-weights file is not calibrated in place (it may be the "
                         "model installed with semkp); calibrate a checkpoint of semkp.train, "
                         "e.g. one fine-tuned from it with init_from=", path)
    meta = ckpt["hyper_parameters"]["meta"]
    if calibration.get("threshold") is None:
        meta.pop("low_confidence", None)
    else:
        meta["low_confidence"] = float(calibration["threshold"])
    meta["low_confidence_calibration"] = _json_safe(dict(calibration))
    with io.atomic_path(path) as tmp:
        torch.save(ckpt, tmp)


def calibration_line(label: str, cal: Mapping) -> str:
    if cal.get("threshold") is None:
        return (f"calibrate: {label}: no keypoint with error > {cal['error_limit_cm']:g} cm in "
                f"{cal['n_keypoints']} keypoints of {cal['n_scans']} scan(s), {cal['scans']}: no "
                "threshold stored (predict keeps 0.6)")
    others = ("no keypoint had a smaller error" if cal["false_flag_rate"] is None else
              f"{100 * cal['false_flag_rate']:.0f} % of the {cal['n_keypoints'] - cal['n_bad']} other keypoint(s)")
    return (f"calibrate: {label}: low_confidence = {cal['threshold']:.4f} (flags "
            f"{100 * cal['recall_achieved']:.0f} % of the {cal['n_bad']} keypoints with error > "
            f"{cal['error_limit_cm']:g} cm; {others}; {cal['n_inputs']} inputs of "
            f"{cal['n_scans']} scan(s), {cal['scans']})")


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
    preds = [load_model(c, cfg.get("device", "cpu"), cfg.get("min_points")) for c in _checkpoints(cfg)]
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
        from semkp.evaluate import default_out_dir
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
    mode=calibrate; repeated ckpt=A ckpt=B -> ckpt=[A,B]; faults=a,b -> faults=[a,b]
    (Hydra would read a comma list as a sweep)."""
    args = list(argv)
    if args and args[0] in ("calibrate", "evaluate"):
        args = [f"mode={args[0]}"] + args[1:]
    ckpts = [a.split("=", 1)[1] for a in args if a.startswith("ckpt=")]
    if len(ckpts) > 1:
        quoted = ",".join("'" + c.replace("\\", "\\\\").replace("'", "\\'") + "'" for c in ckpts)
        first = next(i for i, a in enumerate(args) if a.startswith("ckpt="))
        args = [a for a in args if not a.startswith("ckpt=")]
        args.insert(first, f"ckpt=[{quoted}]")
    return [f"faults=[{a.split('=', 1)[1]}]" if a.startswith("faults=") and "," in a
            and "[" not in a else a for a in args]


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
    cb = trainer.checkpoint_callback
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
    config composed in a test) the backbone's class or the aug parts enabled."""
    try:
        from hydra.core.hydra_config import HydraConfig
        if HydraConfig.initialized():
            return str(HydraConfig.get().runtime.choices.get(group))
    except Exception:  # pragma: no cover
        pass
    node = cfg.get(group) or {}
    if group == "aug":
        on = [k for k, v in node.items() if isinstance(v, Mapping) and v.get("enabled")]
        return "none" if not on else ("all" if len(on) == len(node) else "+".join(on))
    return str(node.get("_target_", group)).split(".")[-1]


def _same_step(a: Path, b: str | Path) -> bool:
    import torch
    try:
        load = lambda p: torch.load(p, map_location="cpu", weights_only=True, mmap=True)
        return int(load(a)["global_step"]) == int(load(b)["global_step"])
    except Exception:
        return False


if __name__ == "__main__":
    from semkp.cli import hydra_entry
    sys.argv = [sys.argv[0], *cli_arguments(sys.argv[1:])]
    hydra_entry("robustness", main)
