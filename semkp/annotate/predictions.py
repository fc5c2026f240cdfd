"""Where the app's first-draft keypoints come from: a model, or semkp.inference.predict's files.

    ModelPredictions   a checkpoint (ckpt=PATH, or ckpt=pretrained: resolve_checkpoint);
                       predicts every listed scan in a background thread, least recently
                       listed last, and any scan the page opens at once
    FilePredictions    the NAME.json files `python -m semkp.inference.predict` wrote (keypoints and
                       confidences, no heat), by default ROOT/predictions/

Both answer `status(name, key)` (for the list: None when there is no prediction, else
{state: done | pending | failed, confidence, plausibility, error}) and `get(name, path,
key)` ({keypoints (m, 3) metres, confidence (m,), plausibility, placed (m,) bool or None,
method, heat (n, m) uint8 or None, error, source}). `key` is the PLY's (mtime_ns, size):
a cloud that changes is predicted again.

`plausibility` is the keypoint configuration's energy under the checkpoint's shape
decoder (semkp.shape: -log heat + weight * d2 / 2; higher: less like a hot animal), None
when the checkpoint (or the file) has none; `placed` marks the keypoints the shape decoder put
where the others say because their heat had no support. The review queue sorts by the
first and the page marks the second: both point at a prediction to check by eye.
"""
from __future__ import annotations

import json
import queue
import threading
from collections import OrderedDict
from pathlib import Path

import numpy as np

from semkp.errors import SemkpError
from semkp.scan import KeypointSchema

#: Heat maps kept in memory (20000 x 6 uint8 = 120 kB each); keypoints and confidences
#: are kept for every scan.
HEAT_CACHE = 32


def resolve_checkpoint(ckpt: str | Path) -> Path:
    """ckpt=PATH as a Path; ckpt=pretrained: the model bundled with semkp
    (`semkp.pretrained.path()`), or SemkpError when this installation has none. The
    project's one resolution of the name, semkp.inference.resolve_checkpoint."""
    from semkp.inference import resolve_checkpoint as resolve
    return resolve(ckpt)


def quantize_heat(heat: np.ndarray) -> np.ndarray:
    """(n, m) heat in [0, 1] -> (n, m) uint8, heat * 255 rounded (0.002 steps: enough to
    colour a cloud, a quarter of float32's bytes on the wire)."""
    return np.round(np.clip(heat, 0.0, 1.0) * 255.0).astype(np.uint8)


def plausibility_value(value) -> float | None:
    """A prediction's plausibility (energy) as the API carries it: a float rounded to 4 decimals (as
    predict's JSON), None when there is none or it is not finite (JSON has no inf, and a
    row without a number sorts with those that have no shape model)."""
    if value is None or isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        return None
    value = float(value)
    return round(value, 4) if np.isfinite(value) else None


def blank(key, source: str, error: str | None = None) -> dict:
    """A result without keypoints: a scan that could not be predicted (its row shows
    `error`), or one whose file is still to be read. Every result has the same keys."""
    return {"key": key, "keypoints": None, "confidence": None, "plausibility": None,
            "placed": None, "method": None, "error": error, "source": source}


class ModelPredictions:
    """A loaded semkp.inference.Predictor over the folder's scans (see the module docstring)."""

    def __init__(self, predictor, clouds: str | Path, *, method: str, radius: float, seed: int):
        # method, radius, seed: conf/annotate.yaml's (as predict's)
        self.predictor = predictor
        self.clouds = Path(clouds)  # ROOT/clouds: where the worker finds NAME.ply
        self.method, self.radius, self.seed = method, float(radius), int(seed)
        # method=shape without a shape model in the checkpoint: one line now, not per scan
        self.resolved = predictor.method_of(method)
        self._done: dict[str, dict] = {}             # name -> result without heat
        self._heat: OrderedDict[str, tuple] = OrderedDict()  # name -> (key, heat)
        self._lock = threading.Lock()                # the two dicts above
        self._model = threading.Lock()               # one forward pass at a time
        self._queue: queue.Queue = queue.Queue()
        self._queued: set[str] = set()
        threading.Thread(target=self._work, name="annotate-predict", daemon=True).start()

    def describe(self) -> dict:
        p = self.predictor
        return {"kind": "model", "path": None if p.path is None else str(p.path),
                "n_points": p.n_points, "method": self.resolved,
                "shape_model": p.decoder is not None}

    def status(self, name: str, key) -> dict:
        with self._lock:
            r = self._done.get(name)
            if r is not None and r["key"] == key:
                return {"state": "failed" if r["error"] else "done",
                        "confidence": r["confidence"], "plausibility": r["plausibility"],
                        "error": r["error"]}
            if name not in self._queued:
                self._queued.add(name)
                self._queue.put((name, key))
        return {"state": "pending", "confidence": None, "plausibility": None, "error": None}

    def get(self, name: str, path: Path, key) -> dict:
        """The prediction for the scan, computed now when missing or stale (or when its
        heat left the cache)."""
        with self._lock:
            r, h = self._done.get(name), self._heat.get(name)
            if r is not None and r["key"] == key and r["error"]:
                return {**r, "heat": None}
            if r is not None and r["key"] == key and h is not None and h[0] == key:
                self._heat.move_to_end(name)
                return {**r, "heat": h[1]}
        return self._compute(name, path, key)

    def _compute(self, name: str, path: Path, key) -> dict:
        from semkp.inference.predict import predict_scan
        with self._model:
            try:
                p = predict_scan(self.predictor, path, method=self.method, radius=self.radius,
                                 seed=self.seed, full_cloud=True, tta=1)  # heat for every point
                placed = (np.zeros(len(p.confidence), bool) if p.placed is None
                          else np.asarray(p.placed, bool))
                r = {"key": key, "keypoints": p.keypoints.astype(np.float64),
                     "confidence": p.confidence.astype(np.float64),
                     "plausibility": plausibility_value(p.plausibility), "placed": placed,
                     "method": p.method, "error": None, "source": "model"}
                heat = quantize_heat(p.heat)
            except SemkpError as e:
                r, heat = blank(key, "model", str(e)), None
        with self._lock:
            self._done[name] = r
            if heat is not None:
                self._heat[name] = (key, heat)
                self._heat.move_to_end(name)
                while len(self._heat) > HEAT_CACHE:
                    self._heat.popitem(last=False)
        return {**r, "heat": heat}

    def _work(self) -> None:
        """Predict the scans the list asked about, in the order it asked."""
        while True:
            name, key = self._queue.get()
            with self._lock:
                self._queued.discard(name)
                r = self._done.get(name)
            path = self.clouds / f"{name}.ply"  # names come from ScanFolder's listing
            if (r is not None and r["key"] == key) or not path.is_file():
                continue
            try:
                self._compute(name, path, key)
            except Exception as e:  # a bug must not kill the worker: report it on the row
                with self._lock:
                    self._done[name] = blank(key, "model", f"prediction failed "
                                                                f"({type(e).__name__}: {e})")


class FilePredictions:
    """The NAME.json files of `python -m semkp.inference.predict` in `folder` (no heat; plausibility
    and placed where predict wrote them, i.e. from a checkpoint with a shape model)."""

    def __init__(self, folder: str | Path, schema: KeypointSchema):
        self.folder = Path(folder).expanduser()
        self.schema = schema
        self._cache: dict[str, tuple] = {}  # name -> (json's (mtime_ns, size), result)
        self._lock = threading.Lock()

    def describe(self) -> dict:
        return {"kind": "files", "path": str(self.folder)}

    def _read(self, name: str) -> dict | None:
        path = self.folder / f"{name}.json"
        try:
            st = path.stat()
        except FileNotFoundError:
            return None
        key = (st.st_mtime_ns, st.st_size)
        with self._lock:
            hit = self._cache.get(name)
        if hit is not None and hit[0] == key:
            return hit[1]
        r = blank(key, str(path))
        try:
            info = json.loads(path.read_text())
            kps = info["keypoints"]
            names = [k["name"] for k in kps]
            if names != list(self.schema.names):
                raise SemkpError(f"prediction's keypoints {names} are not the schema's "
                                 f"{list(self.schema.names)}", path)
            kp = np.array([k["position"] for k in kps], dtype=np.float64).reshape(-1, 3)
            conf = np.array([k["confidence"] for k in kps], dtype=np.float64)
            if not (np.isfinite(kp).all() and np.isfinite(conf).all()):
                raise SemkpError("prediction holds NaN or inf", path)
            placed = np.array([bool(k.get("placed", False)) for k in kps], dtype=bool)
            method = info.get("method")
            r.update(keypoints=kp, confidence=conf, placed=placed,
                     method=method if isinstance(method, str) else None,
                     plausibility=plausibility_value(info.get("plausibility")))
        except SemkpError as e:
            r["error"] = str(e)
        except (OSError, ValueError, KeyError, TypeError) as e:
            r["error"] = str(SemkpError(f"not a semkp.inference.predict JSON ({type(e).__name__}: {e})",
                                        path))
        with self._lock:
            self._cache[name] = (key, r)
        return r

    def status(self, name: str, key) -> dict | None:
        r = self._read(name)
        if r is None:
            return None
        return {"state": "failed" if r["error"] else "done", "confidence": r["confidence"],
                "plausibility": r["plausibility"], "error": r["error"]}

    def get(self, name: str, path: Path, key) -> dict | None:
        r = self._read(name)
        return None if r is None else {**r, "heat": None}
