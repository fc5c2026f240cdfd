"""`python -m semkp.inference.predict [ckpt=PATH] input=PATH [out=DIR]`: keypoints for new scans.

Without `ckpt=` (or with `ckpt=pretrained`) it uses the model bundled with semkp
(semkp.pretrained: a PointNet++ trained on the default synthetic data) and says so.
Needs only the checkpoint: its `hyper_parameters["meta"]` (semkp.train.checkpoint_meta)
carries the backbone config, the keypoint schema, the target form and the scans'
point count. `input` is one scan or a folder of them: PLY (with or without camera
labels), or npz in the original layout (only `vertices` is read). A folder in the
original layout (ROOT/clouds, ROOT/preprocessed_data) is read from those subfolders.

Per scan NAME, written to `out` (default: INPUT_FOLDER/predictions):
    NAME.csv   the keypoints, m rows "x,y,z" in schema order (the annotation format)
    NAME.json  per keypoint: name, position, confidence (peak predicted heat, [0, 1]),
               low_confidence (confidence < low_confidence threshold), peak point index,
               placed (put where the others say by the shape decoder: its heat had no
               support); with tta=K > 1 also spread_cm (how far the K views' answers
               scatter). Per scan: method (the extraction used; method=auto, the
               default, is `shape` when the checkpoint carries a keypoint shape model,
               else `refined`), plausibility (the configuration's energy under that
               shape model's decoder, -log heat + weight * d2 / 2: higher is less like
               a hot animal; null without one) and shape_d2 (its d2 alone)
    NAME.ply   every point of the input scan, coloured by predicted heat (each point in
               its hottest keypoint's colour, blended from grey by that heat; a point
               the model did not see, in a subsampled scan, takes the heat of its
               nearest point that it saw; full_cloud=false writes only those), then
               the keypoint markers: a small sphere of 42 vertices around each predicted
               keypoint, in that keypoint's colour, darker. A per-vertex int property
               `keypoint` is -1 on cloud points and j on keypoint j's marker vertices,
               so `keypoint < 0` gives back the cloud.
    NAME.png   three fixed rig views (side y-z, top y-x, front x-z) of the same colours

A scan with more points than the model was trained on (meta n_points) is subsampled
as preprocess does (seeded by seed and the scan name); a smaller one is used as is,
unless it is far smaller than the model's input (`min_points`, by default PointNet++'s
first sampling level, or a tenth of n_points for other backbones): then it is refused.
The low-confidence threshold is the checkpoint's calibrated one (meta `low_confidence`,
written by `python -m semkp.robustness calibrate` or by training with a `robustness`
config) unless `low_confidence=` is given; a checkpoint without one uses 0.6.
`tta=K` (default 1, the single pass) predicts from K views of the scan and their averaged
heat (semkp.tta); K = 1 is exactly the single pass.

Bad input (missing or foreign checkpoint, NaN coordinates, too few points, a PLY
without coordinates) is one line "FAILED FILE: problem" (or "error: ..." when nothing
can run); the other scans of a folder are still processed; exit status 1 if any failed.
Every file is written to a temp name and the four are renamed only when all four are
complete, so a failed scan leaves nothing behind.
"""
from __future__ import annotations

import contextlib
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from semkp import io
from semkp.errors import SemkpError
from semkp.inference.keypoints import METHOD_CHOICES
from semkp.scan import KeypointSchema
from semkp.inference.predictor import (Predictor, input_rows, load_model, low_confidence_of, model_line,
                             parse_low_confidence)

SCAN_SUFFIXES = (".ply", ".npz")



# ----------------------------------------------------------------------------- scans
def find_inputs(path: str | Path) -> list[Path]:
    """The scans to predict: one file, or a folder's *.ply and *.npz (an original-layout
    ROOT: its clouds/*.ply, else its preprocessed_data/*.npz), sorted by name. When a
    folder holds NAME.ply and NAME.npz, the PLY (the raw scan) is used."""
    path = Path(path).expanduser()
    if path.is_file():
        if path.suffix.lower() not in SCAN_SUFFIXES:
            raise SemkpError(f"not a scan file: expected {' or '.join(SCAN_SUFFIXES)}", path)
        return [path]
    if not path.is_dir():
        raise SemkpError("input not found", path)
    for sub in (io.CLOUDS, io.PREPROCESSED):
        if (path / sub).is_dir() and any((path / sub).iterdir()):
            path = path / sub
            break
    files = {}
    for f in sorted(path.iterdir()):
        if f.is_file() and f.suffix.lower() in SCAN_SUFFIXES and not io.is_temp_or_hidden(f):
            if f.stem not in files or f.suffix.lower() == ".ply":
                files[f.stem] = f
    if not files:
        raise SemkpError("no scans (*.ply or *.npz) in this folder", path)
    return [files[k] for k in sorted(files)]


def read_points(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """(points (n, 3) float32, camera (n,) int64 or None) of a PLY or npz scan.
    SemkpError on unreadable files, missing coordinates or NaN/inf coordinates."""
    if path.suffix.lower() == ".ply":
        raw = io.read_ply(path)
        points, camera = raw["points"], raw["camera"]
    else:
        try:
            with np.load(path, allow_pickle=False) as z:
                if "vertices" not in z:
                    raise SemkpError("npz has no 'vertices' field (the original layout's "
                                     "coordinates)", path)
                points = np.asarray(z["vertices"])
                camera = np.asarray(z["labels"]).astype(np.int64) if "labels" in z else None
        except SemkpError:
            raise
        except Exception as e:
            raise SemkpError(f"npz is unreadable ({type(e).__name__}: {e})", path) from None
        if points.ndim != 2 or points.shape[1] != 3:
            raise SemkpError(f"npz vertices are {points.shape}, expected (n, 3)", path)
        if points.dtype.kind not in "fiu":  # strings would parse, complex lose a part
            raise SemkpError(f"npz vertices have dtype {points.dtype}, expected real numbers",
                             path)
        with np.errstate(over="ignore"):  # float64 beyond float32: inf, refused below
            points = points.astype(np.float32)
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise SemkpError(f"{int(bad.sum())} of {len(points)} point(s) have NaN or inf "
                         "coordinates (remove them before predicting)", path)
    return points, camera


# ----------------------------------------------------------------------------- outputs
@dataclass
class ScanPrediction:
    name: str
    source: Path
    points: np.ndarray          # (n, 3) the points the model saw
    heat: np.ndarray            # (n, m)
    keypoints: np.ndarray       # (m, 3)
    confidence: np.ndarray      # (m,)
    peak: np.ndarray            # (m,) row of each channel's peak in `points`
    n_input: int
    n_used: int = 0             # points the model saw (= len(points) unless spread back)
    seconds: float = 0.0
    spread: np.ndarray | None = None   # (m,) metres, the tta views' spread (tta > 1)
    tta: int = 1
    mirror: bool = False               # heats averaged with the mirrored scan's (semkp.models.mirror)
    method: str = "refined"            # the extraction used (method=auto resolved)
    plausibility: float | None = None  # the decoder's energy of the keypoints (None: no shape model)
    shape_d2: float | None = None      # their d2 under the shape model alone (None: none)
    placed: np.ndarray | None = None   # (m,) bool: placed from the others (method shape)
    missing_cameras: list | None = None  # the rig's cameras with no point in the scan, as the
                                         # shape decoder read them (None: not read)


def prediction_json(p: ScanPrediction, schema: KeypointSchema, method: str, radius: float,
                    threshold: float, ckpt: Path | None, threshold_source: str = "given",
                    shape_refine: float | None = None, heat_fit: float | None = None,
                    heat_fit_peak: str | None = None, heat_fit_share: float | None = None) -> dict:
    """One scan's JSON. `shape_refine` (m^2): the shape decoder's joint refinement,
    `heat_fit` (m): its heat fit's radius, `heat_fit_peak`: how that fit read the heats
    (semkp.shape.heat_fit) and `heat_fit_share` the free fit's share with the peak
    "blend", written when the keypoints are the decoder's."""
    kps = []
    for j, name in enumerate(schema.names):
        c = float(p.confidence[j])
        kps.append({"index": j, "name": name,
                    "position": [float(v) for v in p.keypoints[j]],
                    "confidence": round(c, 6), "low_confidence": bool(c < threshold),
                    "peak_point": int(p.peak[j])})
        if p.tta > 1 and p.spread is not None:
            kps[-1]["spread_cm"] = round(float(p.spread[j]) * 100.0, 4)
        if p.placed is not None:
            kps[-1]["placed"] = bool(p.placed[j])
    return {"scan": p.name, "source": str(p.source), "checkpoint": str(ckpt) if ckpt else None,
            "n_points_input": int(p.n_input), "n_points_used": int(p.n_used or p.points.shape[0]),
            "n_points_written": int(p.points.shape[0]),
            "method": p.method, "radius_m": float(radius) if p.method in ("refined", "shape") else None,
            "shape_refine_m2": float(shape_refine) if p.method == "shape" and shape_refine is not None else None,
            "heat_fit_m": float(heat_fit) if p.method == "shape" and heat_fit is not None else None,
            "heat_fit_peak": heat_fit_peak if p.method == "shape" and heat_fit else None,
            "heat_fit_share": heat_fit_share if p.method == "shape" and heat_fit else None,
            "plausibility": None if p.plausibility is None else round(float(p.plausibility), 4),
            "shape_d2": None if p.shape_d2 is None else round(float(p.shape_d2), 4),
            "missing_cameras": p.missing_cameras,
            "low_confidence_threshold": float(threshold),
            "low_confidence_source": threshold_source, "tta": int(p.tta), "mirror": bool(p.mirror),
            "any_low_confidence": any(k["low_confidence"] for k in kps),
            "keypoints": kps}


def write_prediction(out_dir: Path, p: ScanPrediction, schema: KeypointSchema, info: dict,
                     png: bool = True) -> list[Path]:
    """Write NAME.{csv,json,ply,png} (see the module docstring); all four renamed into
    place only after all four are written."""
    from semkp import viz
    m = schema.m
    palette = viz.keypoint_palette(m)
    marks = viz.marker_points(p.keypoints)
    k = marks.shape[0] // m
    cloud_rgb = viz.heat_colors(p.heat, palette)
    mark_rgb = np.repeat(palette * 0.55, k, axis=0)
    kp_id = np.concatenate([np.full(p.points.shape[0], -1), np.repeat(np.arange(m), k)])
    png_bytes = None
    if png:
        title = (f"{p.name}: predicted keypoints (circles), labels = confidence; "
                 f"{p.points.shape[0]} points")
        png_bytes = viz.figure_png(viz.prediction_figure(
            p.points, p.heat, p.keypoints, schema.names, confidence=p.confidence, title=title))
    paths = [out_dir / f"{p.name}.{ext}" for ext in ("csv", "json", "ply", "png")]
    with contextlib.ExitStack() as stack:
        tmp = [stack.enter_context(io.atomic_path(q)) for q in (paths if png else paths[:3])]
        # Each writer below is itself atomic onto the temp name.
        io.write_annotations(tmp[0], p.keypoints)
        with io.atomic_path(tmp[1]) as t:
            t.write_text(json.dumps(info, indent=2) + "\n")
        viz.write_colored_ply(tmp[2], np.concatenate([p.points, marks]),
                              np.concatenate([cloud_rgb, mark_rgb]), {"keypoint": kp_id})
        if png:
            tmp[3].write_bytes(png_bytes)
    return paths if png else paths[:3]


def spread_heat(points: np.ndarray, rows: np.ndarray, heat: np.ndarray) -> np.ndarray:
    """Heat (n, m) for every point of a scan from the heat (k, m) of its rows `rows` (k)
    that the model saw: each point takes its nearest seen point's heat (a seen point
    its own)."""
    from scipy.spatial import cKDTree
    _, nearest = cKDTree(points[rows]).query(points, k=1)
    out = heat[nearest]
    out[rows] = heat  # exact, even where a seen point has a duplicate
    return out


def predict_scan(predictor: Predictor, path: Path, **options) -> ScanPrediction:
    """Read one scan, pick its input rows and predict (SemkpError on bad input).
    `options`: method, radius, seed, full_cloud, tta, tta_fraction, tta_mirror (the
    others of OPTIONS are ignored); what is not given takes conf/predict.yaml's value.
    With `full_cloud` a subsampled scan's heat is spread back to all its points
    (spread_heat); the keypoints and confidences are the model's on the points it saw
    either way. tta > 1: the averaged heat of tta views (semkp.tta.predict_views)."""
    from semkp.inference.tta import predict_views
    o = predict_options(**options)
    method, radius, seed = o["method"], float(o["radius"]), int(o["seed"])
    full_cloud, tta, tta_fraction, tta_mirror = (bool(o["full_cloud"]), int(o["tta"]),
                                                 float(o["tta_fraction"]), bool(o["tta_mirror"]))
    points, camera = read_points(path)
    rows = input_rows(len(points), path.stem, predictor.n_points, predictor.min_points, seed, path)
    t0 = time.perf_counter()
    pts = points[rows]
    r = predict_views(predictor, pts, tta, tta_fraction, tta_mirror, seed, path.stem, method, radius,
                      None if camera is None else camera[rows])
    heat, peak = r["heat"], r["peak"]
    if full_cloud and len(rows) < len(points):
        heat, peak, pts = spread_heat(points, rows, heat), rows[peak], points
    return ScanPrediction(name=path.stem, source=path, points=pts, heat=heat,
                          keypoints=r["keypoints"], confidence=r["confidence"], peak=peak,
                          n_input=len(points), n_used=len(rows), seconds=time.perf_counter() - t0,
                          spread=r["spread"], tta=r["k"], mirror=bool(predictor.mirror), method=r["method"],
                          plausibility=r["plausibility"], shape_d2=r.get("shape_d2"),
                          placed=r["placed"], missing_cameras=r.get("missing_cameras"))


@dataclass
class PredictSummary:
    done: int = 0
    low_confidence: int = 0
    failed: list[tuple[str, str]] = field(default_factory=list)
    seconds: float = 0.0

    def line(self) -> str:
        return (f"predict: {self.done} done ({self.low_confidence} with a low-confidence "
                f"keypoint), {len(self.failed)} failed, {self.seconds:.1f} s")


def default_out_dir(inp: Path) -> Path:
    inp = Path(inp).expanduser()
    base = inp if inp.is_dir() else inp.parent
    if base.name in (io.CLOUDS, io.PREPROCESSED) and inp.is_file():
        base = base.parent
    return base / "predictions"


#: conf/predict.yaml's keys that are options of predict_path (the others name the inputs).
OPTIONS = ("device", "method", "radius", "low_confidence", "seed", "min_points", "png",
           "progress", "full_cloud", "tta", "tta_fraction", "tta_mirror", "mirror", "shape_refine", "heat_fit",
           "missing_cameras")


def predict_options(**given) -> dict:
    """predict_path's options: conf/predict.yaml's values, with `given` over them
    (SemkpError naming an unknown option)."""
    from semkp.cli import conf_values
    unknown = sorted(set(given) - set(OPTIONS))
    if unknown:
        raise SemkpError(f"predict: unknown option {unknown[0]}; expected one of {', '.join(OPTIONS)}")
    values = conf_values("predict")
    return {**{k: values[k] for k in OPTIONS}, **given}


def predict_path(ckpt: str | Path, inp: str | Path, out: str | Path | None = None,
                 log=print, **options) -> PredictSummary:
    """Predict every scan of `inp` with the checkpoint; see the module docstring.
    `options`: any of OPTIONS (device, method, radius, low_confidence, seed, min_points,
    png, progress, full_cloud, tta, tta_fraction, tta_mirror, mirror, shape_refine, heat_fit,
    missing_cameras); the others take
    conf/predict.yaml's values. low_confidence None: the checkpoint's calibrated
    threshold, else 0.6. Raises SemkpError when nothing can run (checkpoint, input path,
    options)."""
    o = predict_options(**options)
    device, method, radius, low_confidence = o["device"], o["method"], float(o["radius"]), o["low_confidence"]
    seed, min_points, png, progress = int(o["seed"]), o["min_points"], bool(o["png"]), bool(o["progress"])
    full_cloud, tta, tta_fraction, tta_mirror = (bool(o["full_cloud"]), o["tta"], o["tta_fraction"],
                                                 bool(o["tta_mirror"]))
    from tqdm import tqdm
    t0 = time.perf_counter()
    if method not in METHOD_CHOICES:
        raise SemkpError(f"method={method}: expected one of {', '.join(METHOD_CHOICES)}")
    if method != "argmax" and not radius > 0:
        raise SemkpError(f"radius={radius}: expected a positive number of metres")
    if int(tta) < 1:
        raise SemkpError(f"tta={tta}: expected a number of views >= 1 (1: the single pass)")
    if int(tta) > 1 and not 0 < float(tta_fraction) <= 1:
        raise SemkpError(f"tta_fraction={tta_fraction}: expected a share in (0, 1]")
    files = find_inputs(inp)
    predictor = load_model(ckpt, device, min_points, mirror=bool(o["mirror"]))
    predictor.set_decoder_overrides(o["shape_refine"], o["heat_fit"], o["missing_cameras"])
    log(model_line(predictor))
    predictor.method_of(method)  # method=shape without a shape model: one line, before any scan
    threshold, source = low_confidence_of(predictor.meta, low_confidence)
    out_dir = Path(out).expanduser() if out not in (None, "") else default_out_dir(Path(inp))
    summary = PredictSummary()
    bar = tqdm(files, desc="predict", unit="scan", file=sys.stderr,
               disable=not progress or len(files) == 1)
    for f in bar:
        try:
            p = predict_scan(predictor, f, method=method, radius=radius, seed=seed,
                             full_cloud=full_cloud, tta=int(tta), tta_fraction=float(tta_fraction),
                             tta_mirror=tta_mirror)
            info = prediction_json(p, predictor.schema, method, radius, threshold,
                                   predictor.path, source, predictor.shape_refine, predictor.heat_fit,
                                   predictor.heat_fit_peak, predictor.heat_fit_share)
            write_prediction(out_dir, p, predictor.schema, info, png)
        except SemkpError as e:
            summary.failed.append((str(e.path or f), str(e)))
            log(f"FAILED {e if e.path else f'{f}: {e}'}")
            continue
        except OSError as e:  # cannot write the outputs
            msg = f"{out_dir}: cannot write predictions ({e.strerror or e})"
            summary.failed.append((str(f), msg))
            log(f"FAILED {f}: {msg}")
            continue
        summary.done += 1
        summary.low_confidence += int(info["any_low_confidence"])
    summary.seconds = time.perf_counter() - t0
    if summary.done:
        log(f"predictions in {out_dir}")
    return summary


def main(cfg) -> int:
    """Hydra entry point body; returns the exit status."""
    err = lambda s: print(s, file=sys.stderr)
    try:
        if cfg.get("input") in (None, "", "???"):
            raise SemkpError("predict needs input=PATH (a scan, or a folder of PLY / npz scans)")
        # no ckpt=: the bundled model (model_line says which model ran)
        ckpt = cfg.get("ckpt") if cfg.get("ckpt") not in (None, "", "???") else "pretrained"
        opts = {k: cfg.get(k) for k in OPTIONS if k in cfg}
        opts["low_confidence"] = parse_low_confidence(opts.get("low_confidence"))
        summary = predict_path(ckpt, cfg.input, cfg.get("out"), log=err, **opts)
    except SemkpError as e:
        err(f"error: {e}")
        return 1
    print(summary.line())
    return 1 if summary.failed else 0


if __name__ == "__main__":
    from semkp.cli import hydra_entry
    hydra_entry("predict", main)
