"""Property-based tests (issue 8): every input either works or raises SemkpError.

Loaders (read_ply, read_annotations, read_npz), preprocess_scan, augment and predict get
random bytes, random valid files and awkward clouds (0-3 points, duplicates, collinear,
coplanar, NaN, huge coordinates, wrong dtypes). Never a bare IndexError/ValueError, a
hang or a NaN target. Example counts and deadlines keep the module to well under a minute.
"""
from __future__ import annotations

import io as pyio
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from semkp import io
from semkp.errors import SemkpError
from semkp.scan import CATTLE, Scan

FAST = settings(max_examples=100, deadline=2000, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
SLOW = settings(max_examples=25, deadline=10000, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _works_or_semkp(fn, *args, **kw):
    """fn's result, or None when it raised SemkpError with a non-empty one-line message."""
    try:
        return fn(*args, **kw)
    except SemkpError as e:
        assert str(e).strip() and "\n" not in str(e).strip(), repr(str(e))
        return None


def _tmp(suffix: str, data: bytes) -> Path:
    d = Path(tempfile.mkdtemp(prefix="semkp_fuzz_"))
    p = d / f"scan{suffix}"
    p.write_bytes(data)
    return p


# ----------------------------------------------------------------------------- clouds
KINDS = ["random", "surface", "duplicates", "collinear", "coplanar", "nan", "huge", "tiny",
         "one_point_repeated"]


def awkward_clouds(max_n: int = 40):
    """(n,3) float64 clouds: random, on a surface, duplicated, collinear, coplanar, with
    NaN/inf, huge or tiny coordinates. Sizes favour the edges (0, 1, 2, 3 points) and the
    rest is drawn by numpy from a drawn seed (hypothesis' own arrays repeat one value)."""

    @st.composite
    def build(draw):
        k = draw(st.one_of(st.integers(0, 3), st.integers(0, max_n)))
        kind = draw(st.sampled_from(KINDS))
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        p = rng.uniform(-1, 1, (k, 3))
        if kind == "surface":
            p /= np.maximum(np.linalg.norm(p, axis=1, keepdims=True), 1e-9)
        elif kind == "duplicates" and k:
            p = p[rng.integers(0, max(1, k // 3), k)]
        elif kind == "collinear":
            p = rng.uniform(-1, 1, (k, 1)) * np.array([0.3, -1.0, 0.5])
        elif kind == "coplanar":
            p[:, 2] = 0.25
        elif kind == "nan" and k:
            p[rng.integers(k), rng.integers(3)] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
        elif kind == "huge":
            p *= draw(st.sampled_from([1e6, 1e20, 1e38]))
        elif kind == "tiny":
            p *= draw(st.sampled_from([1e-6, 1e-30]))
        elif kind == "one_point_repeated" and k:
            p[:] = p[0]
        return p
    return build()


# ----------------------------------------------------------------------------- PLY
@FAST
@given(st.binary(max_size=400))
@example(b"")
@example(b"ply\n")
@example(b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nend_header\n1\n2\n")
@example(b"ply\nformat ascii 1.0\nelement vertex -3\nproperty float x\nproperty float y\n"
         b"property float z\nend_header\n")
@example(b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999999\nproperty float x\n"
         b"property float y\nproperty float z\nend_header\n")
@example(b"ply\nformat ascii 1.0\nelement vertex two\nend_header\n")
@example(b"ply\nformat\nelement\nproperty float\nend_header\n")
def test_read_ply_random_bytes(data):
    for blob in (data, b"ply\nformat ascii 1.0\nelement vertex 1\n" + data):
        out = _works_or_semkp(io.read_ply, _tmp(".ply", blob))
        if out is not None:
            assert out["points"].ndim == 2 and out["points"].shape[1] == 3
            assert out["points"].dtype == np.float32


PLY_TYPES = {"float": "f4", "double": "f8", "int": "i4", "uchar": "u1", "short": "i2"}


@FAST
@given(cloud=awkward_clouds(), fmt=st.sampled_from(["ascii", "binary_little_endian",
                                                     "binary_big_endian"]),
       xyz_type=st.sampled_from(["float", "double", "int"]), label=st.booleans(),
       extra=st.booleans(), cut=st.one_of(st.none(), st.integers(0, 200)))
def test_read_ply_random_valid_and_damaged_files(cloud, fmt, xyz_type, label, extra, cut):
    """Any PLY we can write is read back (the coordinates the dtype can hold); cut short
    it is either still complete or refused."""
    n = len(cloud)
    props = [(c, xyz_type) for c in "xyz"] + ([("label", "uchar")] if label else []) + \
            ([("intensity", "short")] if extra else [])
    end = "<" if fmt != "binary_big_endian" else ">"
    dtype = np.dtype([(p, end + PLY_TYPES[t]) for p, t in props])
    arr = np.zeros(n, dtype)
    with np.errstate(invalid="ignore", over="ignore"):
        for i, c in enumerate("xyz"):
            col = np.nan_to_num(cloud[:, i], nan=0.0, posinf=1e30, neginf=-1e30)
            if xyz_type == "int":
                col = np.clip(np.round(col), -2**31, 2**31 - 1)
            elif xyz_type == "float":
                col = np.clip(col, -3e38, 3e38)
            arr[c] = col
    if label:
        arr["label"] = np.arange(n) % 17
    header = (f"ply\nformat {fmt} 1.0\ncomment fuzz\nelement vertex {n}\n"
              + "".join(f"property {t} {p}\n" for p, t in props) + "end_header\n").encode()
    if fmt == "ascii":
        body = "".join(" ".join(repr(v.item()) for v in row) + "\n" for row in arr).encode()
    else:
        body = arr.tobytes()
    blob = header + body
    if cut is not None:
        blob = blob[:max(0, len(blob) - cut)]
    out = _works_or_semkp(io.read_ply, _tmp(".ply", blob))
    if cut in (None, 0):
        assert out is not None, "a complete PLY was refused"
        want = np.stack([arr[c] for c in "xyz"], 1).astype(np.float32)
        np.testing.assert_array_equal(out["points"], want)
        assert (out["camera"] is not None) == label


# ----------------------------------------------------------------------------- CSV
@FAST
@given(st.one_of(st.text(max_size=200),
                 st.lists(st.lists(st.one_of(st.floats(), st.text(max_size=5)), max_size=4),
                          max_size=8).map(lambda rows: "\n".join(",".join(map(str, r))
                                                                  for r in rows))),
       st.one_of(st.none(), st.integers(0, 8)))
def test_read_annotations_random_text(text, m):
    p = _tmp(".csv", text.encode("utf-8", "surrogatepass"))
    kp = _works_or_semkp(io.read_annotations, p, m)
    if kp is not None:
        assert kp.ndim == 2 and kp.shape[1] == 3 and np.isfinite(kp).all()
        assert m is None or kp.shape[0] == m


@FAST
@given(st.binary(max_size=300))
def test_read_annotations_random_bytes(data):
    _works_or_semkp(io.read_annotations, _tmp(".csv", data), 6)


# ----------------------------------------------------------------------------- NPZ
FIELD_DTYPES = st.sampled_from([np.float32, np.float64, np.int64, np.uint32, np.bool_,
                                np.complex64, "U3"])


@st.composite
def npz_contents(draw):
    n, m = draw(st.integers(0, 6)), draw(st.integers(0, 7))
    good = {"vertices": (n, 3), "normals": (n, 3), "labels": (n,), "curvature": (n,),
            "distance_on_the_manifold": (n, m), "gaussian_distance": (n, m), "indexes": (m,)}
    out = {}
    for key, shape in good.items():
        if draw(st.integers(0, 9)) == 0:
            continue  # field missing
        if draw(st.integers(0, 5)) == 0:
            shape = draw(hnp.array_shapes(min_dims=0, max_dims=3, max_side=5))
        dt = draw(FIELD_DTYPES) if draw(st.integers(0, 5)) == 0 else io.NPZ_FIELDS[key]
        if key == "indexes" and dt == np.int64:
            arr = draw(hnp.arrays(np.int64, shape, elements=st.integers(-2, n + 1)))
        elif np.dtype(dt).kind == "U":
            arr = draw(hnp.arrays(dt, shape, elements=st.text(max_size=3)))
        else:
            arr = draw(hnp.arrays(dt, shape))
        out[key] = arr
    return out


@FAST
@given(contents=npz_contents(), cut=st.one_of(st.none(), st.integers(1, 300)))
@example(contents={"vertices": np.zeros((2, 3)), "indexes": np.zeros(1, np.int64),
                   "distance_on_the_manifold": np.zeros((2, 1)),
                   "labels": np.array(["a", "b"])}, cut=None)
@example(contents={"vertices": np.zeros((2, 3), np.complex64), "indexes": np.zeros(1, np.int64),
                   "distance_on_the_manifold": np.zeros((2, 1))}, cut=None)
def test_read_npz_random_contents(contents, cut):
    buf = pyio.BytesIO()
    np.savez(buf, **contents)
    blob = buf.getvalue()
    if cut is not None:
        blob = blob[: max(0, len(blob) - cut)]
    p = _tmp(".npz", blob)
    scan = _works_or_semkp(io.read_npz, p)
    shapes = _works_or_semkp(io.npz_shapes, p)
    if scan is not None:
        assert shapes is not None, "npz_shapes refused a file read_npz accepts"
        assert np.isfinite(scan.points).all() and np.isfinite(scan.geodesic).all()
        assert scan.geodesic.shape == (scan.n, scan.m)
        from semkp.augment import compute_targets
        t = compute_targets(scan)
        assert np.isfinite(t).all()


# ----------------------------------------------------------------------------- preprocess
@settings(SLOW, max_examples=40)
@given(cloud=awkward_clouds(120), kp_rows=st.lists(st.integers(0, 10**6), min_size=6, max_size=6),
       n_points=st.sampled_from([1, 3, 8, 40, 64]), snap=st.sampled_from([0.05, np.inf]),
       target=st.sampled_from(["reference", "paper"]))
@example(cloud=np.random.default_rng(0).normal(size=(100, 3)), kp_rows=[0, 1, 2, 3, 4, 5],
         n_points=64, snap=np.inf, target="reference")
@example(cloud=np.random.default_rng(1).normal(size=(50, 3)), kp_rows=[0, 0, 9, 3, 4, 5],
         n_points=64, snap=0.05, target="paper")  # padded by repeats, two keypoints on one point
@example(cloud=np.c_[np.random.default_rng(2).uniform(size=(80, 2)), np.zeros(80)],
         kp_rows=[0, 1, 2, 3, 4, 5], n_points=40, snap=np.inf, target="reference")  # coplanar
@example(cloud=np.random.default_rng(3).normal(size=(60, 3)) * 1e15, kp_rows=[0, 1, 2, 3, 4, 5],
         n_points=64, snap=np.inf, target="reference")  # huge
def test_preprocess_scan_awkward_clouds(cloud, kp_rows, n_points, snap, target):
    from semkp.preprocess import preprocess_scan
    d = Path(tempfile.mkdtemp(prefix="semkp_fuzz_"))
    ply, csv, out = d / "clouds" / "a.ply", d / "annotations" / "a.csv", d / "out" / "a.npz"
    with np.errstate(all="ignore"):
        io.write_ply(ply, cloud.astype(np.float32))
    kp = (np.nan_to_num(cloud[[r % len(cloud) for r in kp_rows]], posinf=0, neginf=0)
          if len(cloud) else np.zeros((6, 3)))
    io.write_annotations(csv, kp)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scan = _works_or_semkp(preprocess_scan, ply, csv, out, m=6, n_points=n_points,
                               max_snap_distance=snap, target_form=target)
    if scan is None:
        assert not out.exists() and not list(out.parent.glob(".*")) if out.parent.exists() else True
        return
    back = io.read_npz(out)
    assert back.n == n_points and back.m == 6
    assert np.isfinite(back.geodesic).all() and (back.geodesic >= 0).all()
    with np.load(out) as z:
        g = z["gaussian_distance"]
    assert np.isfinite(g).all() and (g >= 0).all() and (g <= 1).all()


# ----------------------------------------------------------------------------- augment
@st.composite
def scans(draw):
    n, m = draw(st.integers(0, 30)), CATTLE.m
    pts = draw(hnp.arrays(np.float32, (n, 3), elements=st.floats(-3, 3, width=32)))
    scale = draw(st.sampled_from([1.0, 1e-6, 1e6]))
    pts = pts * np.float32(scale)
    cam = draw(hnp.arrays(np.int64, n, elements=st.sampled_from([0, 1, 5, 16, 70000, -3])))
    kpi = (draw(hnp.arrays(np.int64, m, elements=st.integers(-1, n - 1))) if n
           else np.full(m, -1))
    geo = draw(hnp.arrays(np.float64, (n, m), elements=st.floats(0, 5)))
    kp = (np.where((kpi >= 0)[:, None], pts[np.maximum(kpi, 0)], np.float32(0.5)) if n
          else np.full((m, 3), 0.5, np.float32))
    normals = draw(st.sampled_from([None, "unit", "zero"]))
    nrm = (None if normals is None else np.tile([0, 0, 1.0 if normals == "unit" else 0.0], (n, 1)))
    return Scan(points=pts, camera=cam, keypoint_index=kpi, keypoints=kp, geodesic=geo,
                normals=nrm, name="fuzz")


AUG_PARTS = ["calibration", "dropout", "scale", "flip", "shear_sideway", "shear_forward"]


@st.composite
def aug_configs(draw):
    cfg = {}
    for part in AUG_PARTS:
        node = {"enabled": draw(st.booleans())}
        for key, hi in {"calibration": [("rotation_sigma", 1.0), ("translation_sigma", 1.0)],
                        "dropout": [("keep_prob", 1.0)], "scale": [("sigma", 3.0)],
                        "flip": [("prob", 1.0)], "shear_sideway": [("theta_sigma", 3.0)],
                        "shear_forward": [("theta_sigma", 3.0)]}[part]:
            if draw(st.booleans()):
                node[key] = draw(st.one_of(st.floats(0, hi), st.floats(allow_nan=True),
                                           st.just("x"), st.just(None)))
        cfg[part] = node
    return cfg


@FAST
@given(scan=scans(), cfg=aug_configs(), seed=st.integers(0, 2**32 - 1),
       form=st.sampled_from(["reference", "paper"]), extras=st.booleans())
def test_augment_random_scans_and_configs(scan, cfg, seed, form, extras):
    from semkp.augment import apply, sample_params
    rng = np.random.default_rng(seed)
    params = _works_or_semkp(sample_params, rng, cfg, np.unique(scan.camera), CATTLE)
    if params is None:
        return
    with np.errstate(all="ignore"):
        out = _works_or_semkp(apply, scan, params, {"form": form, "eps": 10.0}, extras=extras)
    if out is None:
        return
    s2, targets = out
    assert targets.shape == (s2.n, scan.m) and targets.dtype == np.float32
    assert np.isfinite(targets).all() and (targets >= 0).all() and (targets <= 1).all()
    assert np.isfinite(s2.points).all()


# ----------------------------------------------------------------------------- predict
@pytest.fixture(scope="module")
def predictor(tmp_path_factory):
    import importlib
    import sys
    from semkp.inference import load_model
    # the module pytest collected (rootdir/tests on sys.path) holds the session's checkpoint
    mod = sys.modules.get("test_predict") or importlib.import_module("tests.test_predict")
    tiny = mod.make_tiny_checkpoint(tmp_path_factory)
    return load_model(tiny["ckpt"], min_points=1)  # let tiny clouds reach the network


@settings(max_examples=20, deadline=10000, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(cloud=awkward_clouds(300), as_npz=st.booleans(),
       method=st.sampled_from(["argmax", "refined"]),
       dtype=st.sampled_from(["f4", "f8", "i4", "u1", "U4", "c8", "?"]))
@example(cloud=np.zeros((0, 3)), as_npz=False, method="refined", dtype="f4")
@example(cloud=np.ones((1, 3)), as_npz=False, method="refined", dtype="f4")
@example(cloud=np.array([[0, 0, 0], [1, 0, 0.0]]), as_npz=True, method="refined", dtype="f4")
@example(cloud=np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), as_npz=False, method="argmax",
         dtype="f4")
@example(cloud=np.random.default_rng(0).normal(size=(40, 3)), as_npz=True, method="refined",
         dtype="U4")
@example(cloud=np.random.default_rng(0).normal(size=(40, 3)), as_npz=True, method="refined",
         dtype="c8")
def test_predict_scan_awkward_clouds(predictor, cloud, as_npz, method, dtype):
    from semkp.inference.predict import predict_scan
    d = Path(tempfile.mkdtemp(prefix="semkp_fuzz_"))
    if as_npz:
        path = d / "a.npz"
        with np.errstate(all="ignore"):
            np.savez(path, vertices=cloud.astype(dtype))  # wrong dtypes: the npz path
    else:
        path = d / "a.ply"
        with np.errstate(all="ignore"):
            io.write_ply(path, cloud.astype(np.float32))
    with np.errstate(all="ignore"):
        pts32 = cloud.astype(np.float32)
    pred = _works_or_semkp(predict_scan, predictor, path, method=method)
    if as_npz and dtype in ("U4", "c8", "?"):
        assert pred is None, f"npz vertices of dtype {dtype} were accepted"
    if pred is None:
        return
    assume(len(cloud) > 0)
    assert pred.heat.shape == (len(pred.points), CATTLE.m)
    assert np.isfinite(pred.heat).all() and np.isfinite(pred.confidence).all()
    assert np.isfinite(pred.keypoints).all(), (pts32.min(), pts32.max())
