"""Files in the original implementation's layout (docs/RIG.md), read and written as-is:

    ROOT/clouds/NAME.ply              vertex x, y, z (float), label (uint, camera id),
                                      optionally nx, ny, nz, curvature
    ROOT/annotations/NAME.csv         m rows "x,y,z", no header, in keypoint order
    ROOT/preprocessed_data/NAME.npz   vertices (n,3) f32, normals (n,3) f32, labels (n,) u32,
                                      curvature (n,) f32, distance_on_the_manifold (n,m) f64,
                                      gaussian_distance (n,m) f64, indexes (m,) i64

Every reader raises `SemkpError` naming the file and the problem; every writer writes
a temp file next to the target and renames it, so a killed run never leaves a
half-written file under the final name.
"""
from __future__ import annotations

import contextlib
import os
import re
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import Iterator

import numpy as np

from semkp.errors import SemkpError
from semkp.scan import Scan

CLOUDS, ANNOTATIONS, PREPROCESSED = "clouds", "annotations", "preprocessed_data"

NPZ_FIELDS = {  # name -> dtype, exactly as the original implementation writes them
    "vertices": np.float32, "normals": np.float32, "labels": np.uint32,
    "curvature": np.float32, "distance_on_the_manifold": np.float64,
    "gaussian_distance": np.float64, "indexes": np.int64,
}


_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temp path in the target's folder; rename it onto `path` on success,
    delete it on any error. Same folder, so the rename is atomic on POSIX."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # The writer's pid in the name lets a later run tell a killed run's leftovers
    # (remove_stale_temps) from a live writer's file.
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.{os.getpid()}.", suffix=".tmp" + path.suffix,
                               dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, 0o644 & ~_UMASK)  # mkstemp makes 0600; finished files are ordinary files
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def is_temp_or_hidden(path: str | Path) -> bool:
    """True for dot-files, which include atomic_path's temp files `.NAME.PID.XXXX.tmp.EXT`:
    readers listing a folder skip them (pathlib's glob("*.npz") would match them)."""
    return Path(path).name.startswith(".")


_TEMP_RE = re.compile(r"^\.(?P<stem>.+)\.(?P<pid>\d+)\.[^.]+\.tmp(\.[^.]+)?$")


def remove_stale_temps(folder: str | Path) -> list[Path]:
    """Delete the temp files a killed writer left in `folder` (atomic_path names them
    `.NAME.PID.XXXX.tmp.EXT`); a temp file whose writer process is still alive is kept,
    so a concurrent run is not disturbed. Returns the files removed."""
    folder = Path(folder)
    removed = []
    if not folder.is_dir():
        return removed
    for f in folder.iterdir():
        match = _TEMP_RE.match(f.name)
        if not match or not f.is_file() or pid_alive(int(match["pid"])):
            continue
        with contextlib.suppress(FileNotFoundError):
            f.unlink()
            removed.append(f)
    return removed


def pid_alive(pid: int) -> bool:
    """Whether process `pid` still runs (ours counts as alive); temp files and partial
    folders are named with their writer's pid so a dead writer's leftovers can be told apart."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):
        return False
    except PermissionError:  # another user's live process
        return True
    return True


# ----------------------------------------------------------------------------- PLY
_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


def _parse_ply_header(f, path: Path):
    if f.readline().strip() != b"ply":
        raise SemkpError("not a PLY file (no 'ply' magic)", path)
    fmt, elements = None, []  # elements: [name, count, [(prop, dtype) | (prop, None)]]
    while True:
        line = f.readline()
        if not line:
            raise SemkpError("PLY header has no end_header", path)
        words = line.decode("ascii", "replace").split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "end_header":
            break
        bad = lambda: SemkpError(f"PLY header line '{' '.join(words)[:60]}' is malformed", path)
        if words[0] == "format":
            if len(words) < 2:
                raise bad()
            fmt = words[1]
        elif words[0] == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise bad()  # also a negative or non-numeric count
            elements.append([words[1], int(words[2]), []])
        elif words[0] == "property":
            if not elements:
                raise SemkpError("PLY property before any element", path)
            if len(words) < 3 or (words[1] == "list" and len(words) != 5):
                raise bad()
            if words[1] == "list":
                elements[-1][2].append((words[-1], None))
            elif words[1] in _PLY_TYPES:
                elements[-1][2].append((words[2], _PLY_TYPES[words[1]]))
            else:
                raise SemkpError(f"PLY property type '{words[1]}' unknown", path)
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise SemkpError(f"PLY format '{fmt}' unsupported", path)
    return fmt, elements


def read_ply(path: str | Path) -> dict:
    """Read the vertex element of a point-cloud PLY (ascii or binary).

    Returns a dict: points (n,3) float32, camera (n,) int64 or None (from `label`),
    normals (n,3) float32 or None, curvature (n,) float32 or None.
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            fmt, elements = _parse_ply_header(f, path)
            if not elements or elements[0][0] != "vertex":
                raise SemkpError("PLY has no vertex element first", path)
            _, n, props = elements[0]
            if any(dt is None for _, dt in props):
                raise SemkpError("PLY vertex element has list properties", path)
            names = [p for p, _ in props]
            for need in ("x", "y", "z"):
                if need not in names:
                    raise SemkpError(f"PLY vertex has no '{need}' property", path)
            if len(set(names)) != len(names):
                raise SemkpError(f"PLY vertex properties repeat a name: {names}", path)
            left = os.fstat(f.fileno()).st_size - f.tell()
            if n > left:  # even ascii needs a byte per vertex: a corrupt count, not a hang
                raise SemkpError(f"PLY truncated: header says {n} vertices, {left} bytes follow",
                                 path)
            if fmt == "ascii":
                rows = [f.readline() for _ in range(n)] if n else []
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")  # "input contained no data": checked below
                        data = (np.loadtxt(rows, dtype=np.float64, ndmin=2) if n
                                else np.zeros((0, len(props))))
                except (ValueError, UnicodeDecodeError) as e:
                    raise SemkpError(f"PLY ascii vertex data unreadable ({e})", path) from None
                if data.shape != (n, len(props)):
                    raise SemkpError(f"PLY ascii vertex data is {data.shape}, header says "
                                     f"{(n, len(props))}", path)
                cols = {p: data[:, i] for i, p in enumerate(names)}
            else:
                end = "<" if fmt == "binary_little_endian" else ">"
                dtype = np.dtype([(p, end + dt) for p, dt in props])
                buf = f.read(dtype.itemsize * n)
                if len(buf) < dtype.itemsize * n:
                    raise SemkpError(f"PLY truncated: {len(buf)} of {dtype.itemsize * n} "
                                     "vertex bytes", path)
                arr = np.frombuffer(buf, dtype=dtype, count=n)
                cols = {p: arr[p] for p in names}
    except OSError as e:
        raise SemkpError(f"cannot read PLY ({e.strerror or e})", path) from None
    points = np.stack([cols["x"], cols["y"], cols["z"]], axis=1).astype(np.float32)
    camera = cols["label"].astype(np.int64) if "label" in cols else None
    normals = (np.stack([cols["nx"], cols["ny"], cols["nz"]], axis=1).astype(np.float32)
               if all(k in cols for k in ("nx", "ny", "nz")) else None)
    curvature = cols["curvature"].astype(np.float32) if "curvature" in cols else None
    return {"points": points, "camera": camera, "normals": normals, "curvature": curvature}


def write_ply(path: str | Path, points: np.ndarray, camera: np.ndarray | None = None,
              normals: np.ndarray | None = None, curvature: np.ndarray | None = None) -> None:
    """Write a binary little-endian PLY: x, y, z float, label uint (camera id),
    optionally nx, ny, nz, curvature float. Atomic."""
    points = np.asarray(points)
    n = points.shape[0]
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if camera is not None:
        fields.append(("label", "<u4"))
    if normals is not None:
        fields += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
    if curvature is not None:
        fields.append(("curvature", "<f4"))
    arr = np.empty(n, dtype=np.dtype(fields))
    arr["x"], arr["y"], arr["z"] = points[:, 0], points[:, 1], points[:, 2]
    if camera is not None:
        arr["label"] = np.asarray(camera)
    if normals is not None:
        arr["nx"], arr["ny"], arr["nz"] = normals[:, 0], normals[:, 1], normals[:, 2]
    if curvature is not None:
        arr["curvature"] = curvature
    ply_name = {"<f4": "float", "<u4": "uint"}
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {n}"]
    header += [f"property {ply_name[dt]} {name}" for name, dt in fields]
    header.append("end_header")
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        f.write(arr.tobytes())


# ----------------------------------------------------------------------------- CSV
def read_annotations(path: str | Path, m: int | None = None) -> np.ndarray:
    """Read m rows "x,y,z" (no header) -> (m, 3) float64; checks row count and values."""
    path = Path(path)
    if not path.is_file():
        raise SemkpError("annotation file missing", path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise SemkpError(f"cannot read annotation file ({e})", path) from None
    rows = [r for r in text.splitlines() if r.strip()]
    out = []
    for i, row in enumerate(rows, 1):
        cells = [c.strip() for c in row.split(",")]
        if len(cells) != 3:
            raise SemkpError(f"row {i} has {len(cells)} values, expected 3 (x,y,z)", path)
        try:
            out.append([float(c) for c in cells])
        except ValueError:
            raise SemkpError(f"row {i} is not numeric: '{row.strip()}'", path) from None
    kp = np.array(out, dtype=np.float64).reshape(-1, 3)
    if m is not None and kp.shape[0] != m:
        raise SemkpError(f"{kp.shape[0]} keypoint rows, the schema has {m}", path)
    if not np.isfinite(kp).all():
        raise SemkpError("keypoint coordinates contain NaN or inf", path)
    return kp


def write_annotations(path: str | Path, keypoints: np.ndarray) -> None:
    """Write (m, 3) keypoints as m rows "x,y,z" (full float precision). Atomic."""
    keypoints = np.asarray(keypoints, dtype=np.float64).reshape(-1, 3)
    lines = "".join(f"{x!r},{y!r},{z!r}\n" for x, y, z in keypoints.tolist())
    with atomic_path(path) as tmp:
        tmp.write_text(lines)


# ----------------------------------------------------------------------------- NPZ
def write_npz(path: str | Path, scan: Scan, gaussian: np.ndarray) -> None:
    """Write a preprocessed scan with the original field names and dtypes. Atomic.
    Needs scan.geodesic; normals and curvature default to zeros when absent."""
    if scan.geodesic is None:
        raise SemkpError("scan has no geodesic distances to write", path)
    n = scan.n
    arrays = {
        "vertices": scan.points,
        "normals": scan.normals if scan.normals is not None else np.zeros((n, 3)),
        "labels": scan.camera,
        "curvature": scan.curvature if scan.curvature is not None else np.zeros(n),
        "distance_on_the_manifold": scan.geodesic,
        "gaussian_distance": gaussian,
        "indexes": scan.keypoint_index,
    }
    arrays = {k: np.asarray(v).astype(NPZ_FIELDS[k]) for k, v in arrays.items()}
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)


def read_npz(path: str | Path, keypoints: np.ndarray | None = None) -> Scan:
    """Read a preprocessed npz (original field names) into a Scan.

    The npz holds keypoint indices, not coordinates: the keypoints are the indexed
    vertices unless `keypoints` (m,3) is given (e.g. the annotation CSV).
    A truncated, corrupt or inconsistent file raises SemkpError naming the fix.
    """
    path = Path(path)
    fix = "delete it or rerun preprocess with overwrite=true"
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("vertices", "indexes", "distance_on_the_manifold") if k not in z]
            if missing:
                raise SemkpError(f"npz lacks field(s) {missing}; {fix}", path)
            d = {k: z[k] for k in z.files if k in NPZ_FIELDS}
    except SemkpError:
        raise
    except FileNotFoundError:
        raise SemkpError("npz file missing", path) from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as e:
        raise SemkpError(f"npz is truncated or corrupt ({type(e).__name__}: {e}); {fix}",
                         path) from None
    _check_npz_shapes({k: a.shape for k, a in d.items()}, path)
    for key, a in d.items():  # strings would parse, complex lose a part, bool mean nothing
        if a.dtype.kind not in "fiu":
            raise SemkpError(f"npz {key} has dtype {a.dtype}, expected {np.dtype(NPZ_FIELDS[key])}; "
                             f"{fix}", path)
    v = d["vertices"]
    n = v.shape[0]
    idx = d["indexes"].reshape(-1)
    if idx.dtype.kind not in "iu":
        raise SemkpError(f"npz indexes have dtype {idx.dtype}, expected integers; {fix}", path)
    f32max = float(np.finfo(np.float32).max)  # targets and training run in float32
    for key in ("vertices", "distance_on_the_manifold"):
        a = d[key]
        if a.dtype.kind not in "fiu" or not np.isfinite(a).all() or (a.size and np.abs(a).max() > f32max):
            what = "NaN, inf or values beyond float32" if a.dtype.kind in "fiu" else f"dtype {a.dtype}"
            raise SemkpError(f"npz {key} contain {what}; {fix}", path)
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        raise SemkpError(f"npz keypoint indexes out of range 0..{n - 1}; {fix}", path)
    try:
        return Scan(points=v, camera=d.get("labels"), keypoint_index=idx,
                    keypoints=v[idx] if keypoints is None else keypoints,
                    geodesic=d["distance_on_the_manifold"], normals=d.get("normals"),
                    curvature=d.get("curvature"), name=path.stem)
    except SemkpError as e:
        raise SemkpError(f"{e.problem}; {fix}", path) from None


_NPZ_FIX = "delete it or rerun preprocess with overwrite=true"


def _check_npz_shapes(shapes: dict, path: Path) -> None:
    """Raise SemkpError unless the npz arrays' shapes agree (n vertices, m keypoints)."""
    v = shapes["vertices"]
    if len(v) != 2 or v[1] != 3:
        raise SemkpError(f"npz vertices are {v}, expected (n, 3); {_NPZ_FIX}", path)
    n, m = v[0], int(np.prod(shapes["indexes"]))
    for key, shape in (("labels", (n,)), ("normals", (n, 3)), ("curvature", (n,)),
                       ("distance_on_the_manifold", (n, m)), ("gaussian_distance", (n, m))):
        if key in shapes and tuple(shapes[key]) != shape:
            raise SemkpError(f"npz arrays disagree: {key} is {tuple(shapes[key])}, expected "
                             f"{shape} for {n} vertices and {m} keypoints; {_NPZ_FIX}", path)


def npz_shapes(path: str | Path) -> dict[str, tuple[int, ...]]:
    """{field: shape} of a preprocessed npz from the arrays' headers only (cheap: no array
    is read), checked to agree as `read_npz` checks them. SemkpError naming the file and
    the fix on a missing, truncated, corrupt or inconsistent file."""
    path = Path(path)
    try:
        shapes = {}
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                key = info.filename[:-4] if info.filename.endswith(".npy") else None
                if key not in NPZ_FIELDS:
                    continue
                with zf.open(info) as f:
                    fmt = np.lib.format
                    version = fmt.read_magic(f)
                    read = fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
                    shape, _, _ = read(f)
                shapes[key] = tuple(int(x) for x in shape)
    except FileNotFoundError:
        raise SemkpError("npz file missing", path) from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as e:
        raise SemkpError(f"npz is truncated or corrupt ({type(e).__name__}: {e}); {_NPZ_FIX}",
                         path) from None
    missing = [k for k in ("vertices", "indexes", "distance_on_the_manifold") if k not in shapes]
    if missing:
        raise SemkpError(f"npz lacks field(s) {missing}; {_NPZ_FIX}", path)
    _check_npz_shapes(shapes, path)
    return shapes
