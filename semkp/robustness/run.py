"""The settings of `python -m semkp.robustness` and the faults run over a cohort of scans.

This module holds how faulted scans are scored (`Options`, from conf/robustness.yaml or
a training config's `robustness` node; CLEAN, the fault spec of the unfaulted input) and
the running itself: `score_input` predicts one (faulted) scan as semkp.predict would and
scores it against the clean annotated keypoints, and `run_faults` does that for every
scan, clean and under every fault and severity, with every checkpoint, into one list of
`Record`s per checkpoint. The numbers, outputs and CLI built on them are in
semkp.robustness_metrics, semkp.robustness_outputs and semkp.robustness.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from semkp import io
from semkp.errors import SemkpError
from semkp.robustness.faults import Fault, FaultSettings, apply_fault, fault_list, fault_rng, settings_from_config
from semkp.inference.keypoints import METHOD_CHOICES
from semkp.inference import Predictor, input_rows
from semkp.scan import Scan

CLEAN = Fault("clean", "-", None, 0)
DEFAULT_PCK_CM = (2.0, 5.0, 10.0)


# ----------------------------------------------------------------------------- settings
@dataclass
class Options:
    """How the faulted scans are scored: every value from conf/robustness.yaml or a
    training config's `robustness` node (conf/experiment/robustness.yaml); none is
    defaulted here."""
    faults: list[Fault]
    fault_settings: FaultSettings
    method: str
    radius: float
    pck_cm: tuple
    seed: int
    tta: int
    tta_fraction: float
    tta_mirror: bool
    error_cm: float
    recall: float
    low_confidence: float | None
    limit: int | None
    progress: bool

    #: the keys a config node must give (calibration: error_cm and recall)
    KEYS = ("method", "radius", "pck_cm", "seed", "tta", "tta_fraction", "tta_mirror",
            "calibration", "low_confidence", "limit", "progress", "faults")

    @classmethod
    def from_config(cls, node: Mapping, schema) -> "Options":
        from semkp.cameras import CameraLayout
        from semkp.inference import parse_low_confidence
        missing = [k for k in cls.KEYS if k not in node]
        if missing:
            raise SemkpError(f"robustness config: missing {', '.join(missing)} (see conf/robustness.yaml)")
        layout = CameraLayout.from_config(node["cameras"]) if node.get("cameras") else None
        method = str(node["method"])
        if method not in METHOD_CHOICES:
            raise SemkpError(f"method={method}: expected one of {', '.join(METHOD_CHOICES)}")
        radius = float(node["radius"])
        if not radius > 0:
            raise SemkpError(f"radius={radius}: expected a positive number of metres")
        tta = int(node["tta"])
        if tta < 1:
            raise SemkpError(f"tta={tta}: expected a number of views >= 1")
        cal = node["calibration"] or {}
        if "recall" not in cal or "error_cm" not in cal:
            raise SemkpError(f"robustness config: calibration needs error_cm and recall, got {dict(cal)}")
        if not 0 < float(cal["recall"]) <= 1 or not float(cal["error_cm"]) > 0:
            raise SemkpError(f"calibration: recall must be in (0, 1] and error_cm positive, got "
                             f"{dict(cal)}")
        if tta > 1 and not 0 < float(node["tta_fraction"]) <= 1:
            raise SemkpError(f"tta_fraction={node['tta_fraction']}: expected a share in (0, 1]")
        limit = node["limit"]
        if limit is not None and int(limit) < 1:
            raise SemkpError(f"limit={limit}: expected a positive number of scans or null")
        return cls(faults=fault_list(node.get("fault"), node["faults"]),
                   fault_settings=settings_from_config(node.get("fault"), layout, schema),
                   method=method, radius=radius,
                   pck_cm=tuple(float(r) for r in node["pck_cm"]),
                   seed=int(node["seed"]), tta=tta,
                   tta_fraction=float(node["tta_fraction"]),
                   tta_mirror=bool(node["tta_mirror"]),
                   error_cm=float(cal["error_cm"]),
                   recall=float(cal["recall"]),
                   low_confidence=parse_low_confidence(node["low_confidence"]),
                   limit=None if limit is None else int(limit),
                   progress=bool(node["progress"]))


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
    plausibility: float | None = None  # the decoder's energy of the input (None: no shape model)


def score_input(predictor: Predictor, scan: Scan, truth: np.ndarray, opt: Options,
                name: str) -> dict:
    """Predict one (faulted) scan as `semkp.predict` would (a larger scan subsampled to
    the model's n_points, seeded by name) and score it against truth (m, 3) metres.
    Returns errors (m,) cm, confidence (m,), plausibility (the decoder's energy of the
    single pass's configuration; None without a shape model), and with tta > 1 tta_errors, tta_confidence,
    spread (m,) cm. SemkpError if the scan is too small for the model."""
    from semkp.inference.tta import predict_views
    rows = input_rows(scan.n, name, predictor.n_points, predictor.min_points, opt.seed)
    pts = scan.points[rows]
    r = predict_views(predictor, pts, opt.tta, opt.tta_fraction, opt.tta_mirror, opt.seed,
                      name, opt.method, opt.radius, scan.camera[rows])
    single = r["single"]
    err = lambda kp: np.linalg.norm(kp.astype(np.float64) - truth, axis=1) * 100.0
    out = {"errors": err(single["keypoints"]), "confidence": single["confidence"].astype(np.float64),
           "plausibility": single.get("plausibility")}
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
                                         s.get("tta_confidence"), s.get("spread"),
                                         s.get("plausibility")))
        bar.update(1)
    bar.close()
    return out, skipped
