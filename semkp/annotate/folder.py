"""The scan folder behind the annotation app: what the HTTP API reads and writes.

No HTTP here (that is `server.py`): every method takes plain values and returns plain
values or bytes, and bad input raises `SemkpError` (400), `NotFound` (404) or
`Conflict` (409) with one line naming the file and the problem.

The folder is the original layout (semkp.io):

    ROOT/clouds/NAME.ply          the scans (listed; a scan is a PLY here)
    ROOT/annotations/NAME.csv     m rows "x,y,z" in keypoint order, written atomically
    ROOT/preprocessed_data/*.npz  (re)written in the background after a save (jobs.py)

A scan's state in the list: `broken` (its PLY or CSV cannot be read: the reason is
given), `annotated` (a valid CSV), `predicted` (no CSV, a prediction), `neither`.

Edits made elsewhere are not overwritten silently: each annotation carries a `version`
(a digest of the CSV's bytes, None when there is no CSV); a save names the version it
started from and is refused with Conflict when the file has changed since, unless it
says `force`.

Binary formats (little-endian; a 16-byte header keeps the arrays 4-byte aligned so the
page views them with typed arrays, no copy):

    cloud  b"SKPC", uint32 n, uint32 flags (bit 0: camera ids are from the file),
           uint32 0, then float32 (n, 3) x y z metres, then int32 (n,) camera ids
    heat   b"SKPH", uint32 n, uint32 m, uint32 0, then uint8 (n, m) heat * 255 rounded
"""
from __future__ import annotations

import hashlib
import re
import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from semkp import io
from semkp.errors import SemkpError
from semkp.scan import KeypointSchema

#: A scan name: a plain file stem (no separator, no leading dot, no "..") so that no
#: request can name a file outside ROOT.
SCAN_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9._+-]*$")
CLOUD_MAGIC, HEAT_MAGIC = b"SKPC", b"SKPH"
#: Clouds whose arrays are kept in memory (the list needs only each one's size and
#: error, kept for all; a 20000-point cloud is 400 kB).
CLOUD_CACHE = 16


def _by_value(field: str, sign: float):
    """A list row's sort key: rows with `field` first, by sign * value (1: lowest first,
    -1: highest first), then those without it; ties and the rest by name."""
    return lambda r: (r[field] is None, sign * (r[field] or 0.0), r["name"])


_STATE_ORDER = {"broken": 0, "neither": 1, "predicted": 2, "annotated": 3}
#: The listing's orders (ScanFolder.listing says what each is for).
SORTS = {"name": lambda r: r["name"],
         "doubt": _by_value("min_confidence", 1.0),
         "plausibility": _by_value("plausibility", -1.0),
         "state": lambda r: (_STATE_ORDER[r["state"]], r["name"])}
SORT_KEYS = tuple(SORTS)


class NotFound(SemkpError):
    """A scan (or file) the request names does not exist: HTTP 404."""


class Conflict(SemkpError):
    """The annotation changed on disk since the page opened it: HTTP 409."""


def file_version(path: Path) -> str | None:
    """A short digest of a file's bytes (None if it does not exist): the token a save
    must present to show it started from what is on disk now."""
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    except FileNotFoundError:
        return None


def _stat_key(path: Path) -> tuple[int, int] | None:
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return st.st_mtime_ns, st.st_size


@dataclass
class Cloud:
    """One scan's points as read from its PLY (or the one-line reason it cannot be)."""
    key: tuple[int, int] | None   # (mtime_ns, size) of the PLY it was read from
    points: np.ndarray | None     # (n, 3) float32 metres
    camera: np.ndarray | None     # (n,) int64 camera ids, None when the PLY has no label
    error: str | None = None
    n: int | None = None          # number of points (None when unreadable)


def encode_cloud(points: np.ndarray, camera: np.ndarray | None) -> bytes:
    """(n, 3) points and (n,) camera ids (or None: all 0) -> the cloud format above."""
    n = int(points.shape[0])
    cam = np.zeros(n, np.int32) if camera is None else np.asarray(camera, dtype=np.int32)
    flags = 0 if camera is None else 1
    header = CLOUD_MAGIC + np.array([n, flags, 0], dtype="<u4").tobytes()
    return (header + np.ascontiguousarray(points, dtype="<f4").tobytes()
            + np.ascontiguousarray(cam, dtype="<i4").tobytes())


def encode_heat(heat_u8: np.ndarray) -> bytes:
    """(n, m) uint8 heat -> the heat format above."""
    n, m = heat_u8.shape
    return (HEAT_MAGIC + np.array([n, m, 0], dtype="<u4").tobytes()
            + np.ascontiguousarray(heat_u8, dtype=np.uint8).tobytes())


def parse_keypoints(value, m: int, where: Path) -> np.ndarray:
    """A save's `keypoints` (a list of m [x, y, z]) -> (m, 3) float64, or SemkpError
    naming the first problem (count, shape, an unplaced keypoint, non-finite values)."""
    if not isinstance(value, list):
        raise SemkpError("save needs 'keypoints': a list of [x, y, z]", where)
    if len(value) != m:
        raise SemkpError(f"{len(value)} keypoints sent, the schema has {m}", where)
    for j, row in enumerate(value):
        if row is None:
            raise SemkpError(f"keypoint {j + 1} is not placed; place all {m} before saving",
                             where)
        if (not isinstance(row, list) or len(row) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row)):
            raise SemkpError(f"keypoint {j + 1} is not three numbers [x, y, z]", where)
    try:
        kp = np.array(value, dtype=np.float64)
    except OverflowError:  # a JSON integer beyond float64
        kp = np.array([[float(v) if abs(v) < 1e308 else np.inf for v in row] for row in value])
    bad = np.flatnonzero(~np.isfinite(kp).all(axis=1))
    if bad.size:
        raise SemkpError(f"keypoint {int(bad[0]) + 1} has NaN or infinite coordinates", where)
    return kp


class ScanFolder:
    """ROOT in the original layout, with optional predictions (predictions.py) and
    background preprocessing (jobs.py). Thread-safe: the HTTP server calls it from
    one thread per request."""

    def __init__(self, root: str | Path, schema: KeypointSchema, predictions=None,
                 jobs=None, low_confidence: float = 0.6):
        self.root = Path(root).expanduser()
        self.clouds = self.root / io.CLOUDS
        self.annotations = self.root / io.ANNOTATIONS
        if not self.clouds.is_dir():
            raise SemkpError(f"no '{io.CLOUDS}' folder (expected ROOT/clouds/*.ply)", self.root)
        self.schema = schema
        self.predictions = predictions   # .status(name, key), .get(name, path, key), .describe()
        self.jobs = jobs                 # .submit(name) / .status(name)
        self.low_confidence = float(low_confidence)
        self._summary: dict[str, Cloud] = {}   # every scan read so far, without arrays
        self._arrays: OrderedDict[str, Cloud] = OrderedDict()  # the last CLOUD_CACHE read, whole
        self._lock = threading.Lock()
        self._save_lock = threading.Lock()  # one save at a time: check-then-write is atomic here

    # ------------------------------------------------------------------ names, files
    def names(self) -> list[str]:
        """The scans: stems of ROOT/clouds/*.ply, sorted (temp and hidden files skipped)."""
        return sorted(p.stem for p in self.clouds.glob("*.ply")
                      if p.is_file() and not io.is_temp_or_hidden(p) and SCAN_NAME.match(p.stem))

    def ply_path(self, name: str) -> Path:
        """ROOT/clouds/NAME.ply for a listed scan; NotFound for any other name (a name
        with a separator, a dot-dot or a leading dot can never be listed)."""
        if not isinstance(name, str) or not SCAN_NAME.match(name):
            raise NotFound(f"no scan named {name!r}: a scan name is a file stem of "
                           f"{io.CLOUDS}/*.ply", self.clouds)
        path = self.clouds / f"{name}.ply"
        if not path.is_file():
            raise NotFound(f"no scan '{name}' ({name}.ply is not in this folder)", self.clouds)
        return path

    def csv_path(self, name: str) -> Path:
        return self.annotations / f"{name}.csv"

    def cloud(self, name: str, arrays: bool = True) -> Cloud:
        """The scan's cloud, read once per version of its PLY. arrays=False may return
        it without points and camera (the list needs only its size and error)."""
        path = self.ply_path(name)
        key = _stat_key(path)
        with self._lock:
            hit = (self._arrays if arrays else self._summary).get(name)
            if hit is not None and hit.key == key:
                if arrays:
                    self._arrays.move_to_end(name)
                return hit
        cloud = self._read(path, key)
        with self._lock:
            self._summary[name] = Cloud(key, None, None, cloud.error, cloud.n)
            self._arrays[name] = cloud
            self._arrays.move_to_end(name)
            while len(self._arrays) > CLOUD_CACHE:
                self._arrays.popitem(last=False)
        return cloud

    @staticmethod
    def _read(path: Path, key) -> Cloud:
        try:
            raw = io.read_ply(path)
            pts = raw["points"]
            bad = int((~np.isfinite(pts)).any(axis=1).sum())
            if bad:
                raise SemkpError(f"{bad} of {len(pts)} point(s) have NaN or inf coordinates",
                                 path)
            if len(pts) == 0:
                raise SemkpError("cloud has no points", path)
            if raw["camera"] is not None and raw["camera"].size and (
                    raw["camera"].min() < 0 or raw["camera"].max() > np.iinfo(np.int32).max):
                raise SemkpError("camera ids (label) must be integers in 0..2^31-1", path)
        except SemkpError as e:
            return Cloud(key, None, None, str(e))
        return Cloud(key, pts, raw["camera"], None, len(pts))

    def annotation(self, name: str) -> dict:
        """{keypoints: (m) lists [x, y, z] or None, version, error} of NAME.csv; keypoints
        None when there is no CSV or it cannot be read (error says why)."""
        path = self.csv_path(name)
        version = file_version(path)
        if version is None:
            return {"keypoints": None, "version": None, "error": None}
        try:
            kp = io.read_annotations(path, self.schema.m)
        except SemkpError as e:
            return {"keypoints": None, "version": version, "error": str(e)}
        return {"keypoints": kp.tolist(), "version": version, "error": None}

    # ------------------------------------------------------------------ API bodies
    def info(self) -> dict:
        from semkp.viz import keypoint_palette
        rgb = np.round(keypoint_palette(self.schema.m) * 255).astype(int)
        return {
            "root": str(self.root),
            "keypoints": [{"index": j, "name": n, "color": "#%02x%02x%02x" % tuple(rgb[j])}
                          for j, n in enumerate(self.schema.names)],
            "model": None if self.predictions is None else self.predictions.describe(),
            "low_confidence": self.low_confidence,
            "preprocess": self.jobs is not None,
        }

    def row(self, name: str) -> dict:
        """One line of the scan list (see the module docstring for the states)."""
        cloud = self.cloud(name, arrays=False)
        ann = self.annotation(name)
        pred = (self.predictions.status(name, cloud.key)
                if self.predictions is not None and cloud.error is None else None)
        error = cloud.error or ann["error"]
        if error:
            state = "broken"
        elif ann["keypoints"] is not None:
            state = "annotated"
        elif pred is not None and pred["state"] == "done":
            state = "predicted"
        else:
            state = "neither"
        row = {"name": name, "state": state, "error": error,
               "n_points": cloud.n,
               "annotated": ann["keypoints"] is not None,
               "prediction": None, "prediction_error": None,
               "min_confidence": None, "doubtful_keypoint": None, "low_confidence": None,
               "plausibility": None,
               "preprocess": None if self.jobs is None else self.jobs.status(name)}
        if pred is not None:
            row["prediction"], row["prediction_error"] = pred["state"], pred["error"]
            if pred["state"] == "done":
                conf = np.asarray(pred["confidence"])
                j = int(conf.argmin())
                row.update(min_confidence=round(float(conf[j]), 6),
                           doubtful_keypoint=self.schema.names[j],
                           low_confidence=bool(conf[j] < self.low_confidence),
                           plausibility=pred.get("plausibility"))
        return row

    def listing(self, sort: str = "name") -> dict:
        """{scans: rows in `sort` order, pending: predictions still being computed}.

        sort=doubt is the review queue: scans with a prediction by their lowest keypoint
        confidence, least sure first, then the rest by name. sort=plausibility is the
        other review queue, for a model with a shape model: scans by their keypoints'
        energy under its decoder, least like a hot animal (highest) first, then the rest (no
        prediction yet, or a checkpoint without a shape model) by name. sort=state:
        broken, neither, predicted, annotated (what needs work first), then by name."""
        if sort not in SORT_KEYS:
            raise SemkpError(f"sort={sort}: expected one of {', '.join(SORT_KEYS)}")
        rows = [self.row(n) for n in self.names()]
        rows.sort(key=SORTS[sort])
        pending = sum(r["prediction"] == "pending" for r in rows)
        return {"scans": rows, "pending": pending}

    def scan(self, name: str) -> dict:
        """The list row plus the annotation (keypoints, version) the page edits."""
        row = self.row(name)
        row["annotation"] = self.annotation(name)
        return row

    def cloud_bytes(self, name: str) -> bytes:
        cloud = self.cloud(name)
        if cloud.error:
            raise SemkpError(cloud.error)  # already "PATH: problem"
        return encode_cloud(cloud.points, cloud.camera)

    def prediction(self, name: str) -> dict:
        """The model's keypoints and confidences for the scan (computed now if needed):
        {keypoints (m) [x, y, z], confidence (m), low_confidence (m) bools, has_heat,
        source, method, plausibility (the shape decoder's energy, None without one),
        placed (m) bools: keypoints the shape decoder placed from the others}."""
        pred = self._prediction(name)
        conf = np.asarray(pred["confidence"], dtype=np.float64)
        placed = pred.get("placed")
        return {"keypoints": np.asarray(pred["keypoints"]).tolist(),
                "confidence": [round(float(c), 6) for c in conf],
                "low_confidence": (conf < self.low_confidence).tolist(),
                "has_heat": pred.get("heat") is not None, "source": pred.get("source"),
                "method": pred.get("method"), "plausibility": pred.get("plausibility"),
                "placed": (np.zeros(len(conf), bool) if placed is None
                           else np.asarray(placed, bool)).tolist()}

    def heat_bytes(self, name: str) -> bytes:
        pred = self._prediction(name)
        if pred.get("heat") is None:
            raise NotFound(f"no heat for scan '{name}': predictions read from files carry "
                           "none (start annotate with ckpt=PATH)", self.ply_path(name))
        return encode_heat(pred["heat"])

    def _prediction(self, name: str) -> dict:
        path = self.ply_path(name)
        if self.predictions is None:
            raise NotFound("no predictions: start annotate with ckpt=PATH (or run "
                           "semkp.inference.predict on ROOT first)", path)
        cloud = self.cloud(name, arrays=False)
        if cloud.error:
            raise SemkpError(cloud.error)
        pred = self.predictions.get(name, path, cloud.key)
        if pred is None:
            raise NotFound(f"no prediction for scan '{name}'", path)
        if pred.get("error"):
            raise SemkpError(pred["error"])
        return pred

    # ------------------------------------------------------------------ saving
    def save(self, name: str, body) -> dict:
        """Write NAME.csv from a save request {keypoints, base_version, force} and queue
        its preprocessing. Returns {version, preprocess}. SemkpError on bad keypoints,
        Conflict when the CSV changed since `base_version` (and not `force`)."""
        self.ply_path(name)  # a listed scan, or NotFound
        csv = self.csv_path(name)
        if not isinstance(body, dict):
            raise SemkpError("save needs a JSON object {keypoints, base_version}", csv)
        kp = parse_keypoints(body.get("keypoints"), self.schema.m, csv)
        with self._save_lock:
            now = file_version(csv)
            if now != body.get("base_version") and not body.get("force"):
                what = ("was created" if body.get("base_version") is None else
                        "was deleted" if now is None else "was changed")
                raise Conflict(f"{what} on disk since this scan was opened (by another "
                               "person or program); not overwritten: reload the scan to see "
                               "it, or save again to overwrite it", csv)
            io.write_annotations(csv, kp)
            version = file_version(csv)
        if self.jobs is not None:
            self.jobs.submit(name)
        return {"version": version,
                "preprocess": None if self.jobs is None else self.jobs.status(name)}
