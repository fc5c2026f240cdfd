"""The outputs of `python -m semkp.robustness`: tables, figures, CSV and the written folder.

This module holds how the summary rows become files: `table` (one checkpoint's markdown
table), `render` (robustness.md, with the goal lines and a comparison of several
checkpoints), `fault_figure` (affected RMSE and peak heat against severity),
`instances_csv` (one row per faulted input and keypoint), `_json_safe` (plain JSON
values), `checkpoint_label`, and `evaluate_checkpoints`, which runs every fault with
every checkpoint and writes all of it (robustness.md, robustness.json, instances.csv,
fault_<name>.png) to one folder.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from semkp import io
from semkp.inference import Predictor, low_confidence_of
from semkp.robustness.metrics import _f, goal_lines, input_flags, summarize
from semkp.robustness.run import CLEAN, DEFAULT_PCK_CM, Options, Record, run_faults


# ----------------------------------------------------------------------------- outputs
def table(rows: Sequence[dict], pck_cm: Sequence[float] = DEFAULT_PCK_CM) -> str:
    """The markdown table of one checkpoint's rows."""
    p10 = f"pck{float(max(pck_cm)):g}" if pck_cm else None
    tta = any("tta_rmse_all_cm" in r for r in rows)
    plaus = any("plausibility_mean" in r for r in rows)
    head = ["fault", "severity", "inputs", "RMSE all [cm]", "RMSE affected [cm]", "(clean)",
            *([f"PCK@{float(max(pck_cm)):g} all"] if p10 else []), "heat affected", "(clean)",
            "flagged affected", "AUROC", *(["TTA RMSE all", "TTA RMSE affected", "TTA AUROC heat",
                                            "TTA AUROC spread"] if tta else []),
            *(["plausibility", "AUROC vs clean"] if plaus else []), "note"]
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
        if plaus:
            vals += [_f(r.get("plausibility_mean")), _f(r.get("auroc_plausibility_vs_clean"), 3)]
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
           "cm\" over all keypoints (0.5: chance). With a shape model, *plausibility*: the mean "
           "decoder energy of the inputs (higher: less like an animal), and *AUROC vs clean*: of "
           "it for telling this fault's inputs from the clean scans (0.5: the fault does not show). "
           "Definitions: `semkp/robustness/faults.py`.", ""]
    for res in results:
        out += [f"## {res['label']}", "",
                f"`{res['checkpoint']}`; low-confidence threshold {res['threshold']:.3f} "
                f"({res['threshold_source']}).", "", table(res["rows"], opt.pck_cm), ""]
        goals = goal_lines(res["rows"], opt.recall)
        if goals:
            out += ["Goal (issue 13): " + "; ".join(goals) + ".", ""]
        if res.get("input_flags"):
            from semkp.inference.evaluate import scan_flags_line
            flags = res["input_flags"]
            line = scan_flags_line(flags, " among the clean and faulted inputs", noun="Inputs")
            if flags.get("bad_by_fault"):
                line += " The bad inputs by fault: " + ", ".join(
                    f"{k} {n}" for k, n in flags["bad_by_fault"].items()) + "."
            out += [line, ""]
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
    plaus = any(r.plausibility is not None for rs in records for r in rs)
    if plaus:
        head.append("plausibility")   # the input's, repeated on each of its keypoints' rows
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
                if plaus:
                    v.append("" if r.plausibility is None else f"{r.plausibility:.4f}")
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
                        "rows": summarize(rs, thr, opt.pck_cm, opt.error_cm, notes),
                        "input_flags": input_flags(rs)})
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
