"""`python -m semkp.predict [ckpt=PATH] input=PATH [out=DIR]`: keypoints for new scans.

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
               low_confidence (confidence < low_confidence threshold), peak point index;
               with tta=K > 1 also spread_cm (how far the K views' answers scatter)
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
import pickle
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from semkp import io
from semkp.errors import SemkpError
from semkp.keypoints import DEFAULT_RADIUS, METHODS, confidence, extract_keypoints, peak_index
from semkp.scan import KeypointSchema

#: Points per scan assumed when a checkpoint's meta does not say (preprocess's default).
DEFAULT_N_POINTS = 20000
#: Between the paper's peak heat of a well seen (0.79) and a poorly seen (0.45) keypoint:
#: the threshold of a checkpoint that carries no calibrated one (meta `low_confidence`).
DEFAULT_LOW_CONFIDENCE = 0.6
SCAN_SUFFIXES = (".ply", ".npz")
#: Fewest points any backbone can take (PointNet++ interpolates from 3 neighbours).
NET_MIN_POINTS = 3


# ----------------------------------------------------------------------------- model
def resolve_checkpoint(ckpt: str | Path) -> Path:
    """What a `ckpt=` (or `init_from=`) value names: a path, or `pretrained` for the model
    bundled with semkp (`semkp.pretrained.path()`; SemkpError when this installation has
    none). The one place the name is resolved: predict, evaluate, robustness, annotate
    and train's init_from all come through here (read_checkpoint calls it)."""
    if str(ckpt) != "pretrained":
        return Path(ckpt).expanduser()
    try:
        from semkp import pretrained
    except ModuleNotFoundError as e:
        if e.name not in ("semkp.pretrained", "semkp"):
            raise  # the bundle exists but something it needs is missing: a real error
        raise SemkpError("ckpt=pretrained: no bundled model in this installation; "
                         "pass ckpt=PATH") from None
    return Path(pretrained.path())


def _bundle_as_checkpoint(ckpt: dict, path: Path) -> dict:
    """A bundled-weights file (semkp.pretrained's format) in the layout of a Lightning
    checkpoint of semkp.train: `state_dict` with the `net.` prefix and
    `hyper_parameters.meta`, so every reader of checkpoints takes either."""
    from semkp.pretrained import FORMAT_VERSION
    if ckpt.get("format_version") != FORMAT_VERSION:
        raise SemkpError(f"bundled-weights file of format version {ckpt.get('format_version')!r}; "
                         f"this semkp reads version {FORMAT_VERSION}", path)
    weights, meta = ckpt.get("state_dict"), ckpt.get("meta")
    if not isinstance(weights, dict) or not isinstance(meta, dict):
        raise SemkpError("bundled-weights file without a state_dict and meta", path)
    return {"state_dict": {f"net.{k}": v for k, v in weights.items()},
            "hyper_parameters": {"meta": meta}, "semkp_bundle": True}


def read_checkpoint(path: str | Path, map_location="cpu") -> dict:
    """The checkpoint's dict, checked to be a semkp one (SemkpError naming the file).

    Takes a Lightning checkpoint of semkp.train or a bundled-weights file
    (semkp.pretrained; returned in the Lightning layout, with `semkp_bundle: True`),
    and the name `pretrained` (resolve_checkpoint).
    torch.load with weights_only=True: semkp checkpoints hold plain values only (tensors,
    numbers, strings, dicts), so nothing in the file can run code while it loads.
    """
    path = resolve_checkpoint(path)
    if not path.is_file():
        raise SemkpError("checkpoint not found", path)
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as e:
        text = str(e)
        if "can still be loaded" not in text:  # not a torch file at all
            raise SemkpError("not a readable PyTorch checkpoint", path) from None
        found = re.search(r"GLOBAL (\S+) was not an allowed global", text)
        what = f" ({found.group(1)})" if found else ""
        raise SemkpError(f"checkpoint holds a pickled object{what} that safe loading "
                         "(weights_only) refuses: not a checkpoint of semkp.train", path) from None
    except Exception as e:  # not a zip / pickle, truncated, a class that no longer exists
        raise SemkpError(f"not a readable PyTorch checkpoint ({type(e).__name__}: "
                         f"{str(e).splitlines()[0] if str(e) else ''})", path) from None
    if isinstance(ckpt, dict) and ckpt.get("format") == "semkp-weights":
        ckpt = _bundle_as_checkpoint(ckpt, path)
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt:
        raise SemkpError("not a Lightning checkpoint (no state_dict)", path)
    meta = (ckpt.get("hyper_parameters") or {}).get("meta")
    if not isinstance(meta, dict) or not meta.get("backbone") or not meta.get("keypoints"):
        raise SemkpError("not a semkp checkpoint: hyper_parameters has no meta with the "
                         "backbone and keypoint schema (save it with semkp.train)", path)
    return ckpt


def low_confidence_of(meta: dict | None, override: float | None = None) -> tuple[float, str]:
    """(threshold, where it came from): `override` when given ("override"), else the
    checkpoint meta's calibrated `low_confidence` ("checkpoint"), else 0.6 ("default")."""
    if override is not None:
        value = float(override)
        if not 0.0 <= value <= 1.0:
            raise SemkpError(f"low_confidence={override}: expected a peak heat in [0, 1]")
        return value, "override"
    stored = (meta or {}).get("low_confidence")
    if isinstance(stored, (int, float)) and not isinstance(stored, bool) and 0.0 <= stored <= 1.0:
        return float(stored), "checkpoint"
    return DEFAULT_LOW_CONFIDENCE, "default"


def _first_sampling_level(net) -> int | None:
    """PointNet++'s first FPS level (points it samples from the input), else None."""
    nb = getattr(net, "neighbourhoods", None)
    npoint = getattr(nb, "npoint", None)
    return int(npoint[0]) if npoint else None


@dataclass
class Predictor:
    """A trained backbone with what inference needs (see `load_model`)."""

    net: torch.nn.Module
    schema: KeypointSchema
    meta: dict
    device: torch.device
    n_points: int
    min_points: int
    path: Path | None = None

    @torch.inference_mode()
    def predict(self, points: np.ndarray, method: str = "refined",
                radius: float = DEFAULT_RADIUS) -> dict:
        """points (n, 3) -> dict: heat (n, m), keypoints (m, 3), confidence (m,), peak (m,)."""
        x = torch.from_numpy(np.ascontiguousarray(points, dtype=np.float32))[None].to(self.device)
        h = self.net(x, None)
        return {"heat": h[0].float().cpu().numpy(),
                "keypoints": extract_keypoints(h, x, method, radius)[0].cpu().numpy(),
                "confidence": confidence(h)[0].cpu().numpy(),
                "peak": peak_index(h)[0].cpu().numpy()}


def resolve_device(device: str | None) -> torch.device:
    """'cpu' | 'cuda' | 'cuda:N' | 'auto' (cuda if available)."""
    device = str(device or "cpu")
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise SemkpError(f"device={device} but torch sees no CUDA device; use device=cpu")
    try:
        return torch.device(device)
    except RuntimeError as e:
        raise SemkpError(f"device={device}: {e}") from None


def load_model(ckpt_path: str | Path, device: str = "cpu",
               min_points: int | None = None) -> Predictor:
    """Rebuild the backbone from a checkpoint's meta and load its `net.` weights.
    `ckpt_path`: a Lightning checkpoint, a bundled-weights file, or `pretrained`.

    Nothing of the training config is needed. Raises SemkpError on a missing or foreign
    checkpoint, or weights that do not fit the backbone the meta describes.
    """
    from hydra.utils import instantiate

    path = resolve_checkpoint(ckpt_path)
    dev = resolve_device(device)
    ckpt = read_checkpoint(path, map_location=dev)  # straight onto the GPU with device=cuda
    meta = ckpt["hyper_parameters"]["meta"]
    try:
        schema = KeypointSchema.from_config(meta["keypoints"])
    except SemkpError as e:
        raise SemkpError(f"checkpoint meta: {e}", path) from None
    try:
        net = instantiate(meta["backbone"], out_channels=schema.m)
    except Exception as e:
        raise SemkpError(f"cannot build the backbone of its meta ({type(e).__name__}: "
                         f"{str(e).splitlines()[0] if str(e) else ''})", path) from None
    weights = {k[len("net."):]: v for k, v in ckpt["state_dict"].items() if k.startswith("net.")}
    if not weights:
        raise SemkpError("checkpoint state_dict has no 'net.' weights", path)
    try:
        net.load_state_dict(weights, strict=True)
    except RuntimeError as e:
        first = str(e).splitlines()[0] + " " + (str(e).splitlines()[1].strip() if "\n" in str(e) else "")
        raise SemkpError(f"weights do not fit the backbone of its meta ({first[:200]})", path) from None
    net.eval().to(dev)
    n_points = int(meta.get("n_points") or DEFAULT_N_POINTS)
    if min_points is None:
        first = _first_sampling_level(net)
        min_points = first if first is not None else max(1, n_points // 10)
    # whatever is asked, a cloud needs NET_MIN_POINTS (PointNet++'s feature propagation
    # interpolates from 3 neighbours; fewer gave a bare ValueError deep in the network)
    return Predictor(net=net, schema=schema, meta=meta, device=dev, n_points=n_points,
                     min_points=max(int(min_points), NET_MIN_POINTS), path=path)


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


def input_rows(n: int, name: str, n_points: int, min_points: int, seed: int = 0,
               path: Path | None = None) -> np.ndarray:
    """Rows of an n-point scan the model sees: a seeded subset of n_points as preprocess
    draws it when n > n_points, else all. SemkpError if n < min_points."""
    from semkp.preprocess import scan_seed, subset_indices
    if n < min_points:
        raise SemkpError(f"scan has {n} points, far fewer than the model's input "
                         f"({n_points} points; at least min_points={min_points} needed)", path)
    if n > n_points:
        return subset_indices(n, n_points, np.random.default_rng(scan_seed(seed, name)))
    return np.arange(n)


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


def prediction_json(p: ScanPrediction, schema: KeypointSchema, method: str, radius: float,
                    threshold: float, ckpt: Path | None, threshold_source: str = "given") -> dict:
    kps = []
    for j, name in enumerate(schema.names):
        c = float(p.confidence[j])
        kps.append({"index": j, "name": name,
                    "position": [float(v) for v in p.keypoints[j]],
                    "confidence": round(c, 6), "low_confidence": bool(c < threshold),
                    "peak_point": int(p.peak[j])})
        if p.tta > 1 and p.spread is not None:
            kps[-1]["spread_cm"] = round(float(p.spread[j]) * 100.0, 4)
    return {"scan": p.name, "source": str(p.source), "checkpoint": str(ckpt) if ckpt else None,
            "n_points_input": int(p.n_input), "n_points_used": int(p.n_used or p.points.shape[0]),
            "n_points_written": int(p.points.shape[0]),
            "method": method, "radius_m": float(radius) if method == "refined" else None,
            "low_confidence_threshold": float(threshold),
            "low_confidence_source": threshold_source, "tta": int(p.tta),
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


def predict_scan(predictor: Predictor, path: Path, method: str = "refined",
                 radius: float = DEFAULT_RADIUS, seed: int = 0,
                 full_cloud: bool = True, tta: int = 1, tta_fraction: float = 0.9,
                 tta_mirror: bool = True) -> ScanPrediction:
    """Read one scan, pick its input rows and predict (SemkpError on bad input). With
    `full_cloud` a subsampled scan's heat is spread back to all its points (spread_heat);
    the keypoints and confidences are the model's on the points it saw either way.
    tta > 1: the averaged heat of tta views (semkp.tta.predict_views)."""
    from semkp.tta import predict_views
    points, _ = read_points(path)
    rows = input_rows(len(points), path.stem, predictor.n_points, predictor.min_points, seed, path)
    t0 = time.perf_counter()
    pts = points[rows]
    r = predict_views(predictor, pts, tta, tta_fraction, tta_mirror, seed, path.stem, method, radius)
    heat, peak = r["heat"], r["peak"]
    if full_cloud and len(rows) < len(points):
        heat, peak, pts = spread_heat(points, rows, heat), rows[peak], points
    return ScanPrediction(name=path.stem, source=path, points=pts, heat=heat,
                          keypoints=r["keypoints"], confidence=r["confidence"], peak=peak,
                          n_input=len(points), n_used=len(rows), seconds=time.perf_counter() - t0,
                          spread=r["spread"], tta=r["k"])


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


def predict_path(ckpt: str | Path, inp: str | Path, out: str | Path | None = None,
                 device: str = "cpu", method: str = "refined", radius: float = DEFAULT_RADIUS,
                 low_confidence: float | None = None, seed: int = 0,
                 min_points: int | None = None, png: bool = True, progress: bool = True,
                 full_cloud: bool = True, tta: int = 1, tta_fraction: float = 0.9,
                 tta_mirror: bool = True, log=print) -> PredictSummary:
    """Predict every scan of `inp` with the checkpoint; see the module docstring.
    low_confidence None: the checkpoint's calibrated threshold, else 0.6.
    Raises SemkpError when nothing can run (checkpoint, input path, options)."""
    from tqdm import tqdm
    t0 = time.perf_counter()
    if method not in METHODS:
        raise SemkpError(f"method={method}: expected one of {', '.join(METHODS)}")
    if method == "refined" and not radius > 0:
        raise SemkpError(f"radius={radius}: expected a positive number of metres")
    if int(tta) < 1:
        raise SemkpError(f"tta={tta}: expected a number of views >= 1 (1: the single pass)")
    if int(tta) > 1 and not 0 < float(tta_fraction) <= 1:
        raise SemkpError(f"tta_fraction={tta_fraction}: expected a share in (0, 1]")
    files = find_inputs(inp)
    predictor = load_model(ckpt, device, min_points)
    log(model_line(predictor))
    threshold, source = low_confidence_of(predictor.meta, low_confidence)
    out_dir = Path(out).expanduser() if out not in (None, "") else default_out_dir(Path(inp))
    summary = PredictSummary()
    bar = tqdm(files, desc="predict", unit="scan", file=sys.stderr,
               disable=not progress or len(files) == 1)
    for f in bar:
        try:
            p = predict_scan(predictor, f, method, radius, seed, full_cloud, int(tta),
                             float(tta_fraction), bool(tta_mirror))
            info = prediction_json(p, predictor.schema, method, radius, threshold,
                                   predictor.path, source)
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


def model_line(predictor: Predictor) -> str:
    """Which model a command uses, in one line (the bundled one with its provenance)."""
    from semkp import pretrained
    if pretrained.is_bundled(predictor.path):
        return f"model: {pretrained.describe()}"
    return f"model: checkpoint {predictor.path}"


def parse_low_confidence(value) -> float | None:
    """A config value that may be null (None), else a number (SemkpError otherwise)."""
    if value in (None, "", "null"):
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        raise SemkpError(f"low_confidence={value!r}: expected a number in [0, 1] or null") from None


def main(cfg) -> int:
    """Hydra entry point body; returns the exit status."""
    err = lambda s: print(s, file=sys.stderr)
    try:
        if cfg.get("input") in (None, "", "???"):
            raise SemkpError("predict needs input=PATH (a scan, or a folder of PLY / npz scans)")
        # no ckpt=: the bundled model (model_line says which model ran)
        ckpt = cfg.get("ckpt") if cfg.get("ckpt") not in (None, "", "???") else "pretrained"
        summary = predict_path(ckpt, cfg.input, cfg.get("out"), device=cfg.device,
                               method=cfg.method, radius=float(cfg.radius),
                               low_confidence=parse_low_confidence(cfg.get("low_confidence")),
                               seed=int(cfg.seed),
                               min_points=cfg.get("min_points"), png=bool(cfg.png),
                               progress=bool(cfg.progress),
                               full_cloud=bool(cfg.get("full_cloud", True)),
                               tta=int(cfg.get("tta", 1)),
                               tta_fraction=float(cfg.get("tta_fraction", 0.9)),
                               tta_mirror=bool(cfg.get("tta_mirror", True)), log=err)
    except SemkpError as e:
        err(f"error: {e}")
        return 1
    print(summary.line())
    return 1 if summary.failed else 0


if __name__ == "__main__":
    from semkp.cli import hydra_entry
    hydra_entry("predict", main)
