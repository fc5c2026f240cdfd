"""Round trips in the original layout, and readers' messages on bad files."""
import numpy as np
import pytest

from semkp import io
from semkp.errors import SemkpError
from semkp.scan import Scan


def test_ply_round_trip_with_all_fields(tmp_path):
    rng = np.random.default_rng(0)
    p, cam = rng.normal(size=(100, 3)).astype(np.float32), rng.integers(0, 17, 100)
    nrm, curv = rng.normal(size=(100, 3)).astype(np.float32), rng.random(100).astype(np.float32)
    io.write_ply(tmp_path / "a.ply", p, camera=cam, normals=nrm, curvature=curv)
    r = io.read_ply(tmp_path / "a.ply")
    np.testing.assert_array_equal(r["points"], p)
    np.testing.assert_array_equal(r["camera"], cam)
    np.testing.assert_array_equal(r["normals"], nrm)
    np.testing.assert_array_equal(r["curvature"], curv)
    assert list(tmp_path.iterdir()) == [tmp_path / "a.ply"]  # no temp file left


def test_ascii_ply_without_labels(tmp_path):
    f = tmp_path / "b.ply"
    f.write_text("ply\nformat ascii 1.0\ncomment hi\nelement vertex 2\nproperty float x\n"
                 "property float y\nproperty float z\nend_header\n1 2 3\n4 5 6\n")
    r = io.read_ply(f)
    assert r["points"].tolist() == [[1, 2, 3], [4, 5, 6]] and r["camera"] is None


@pytest.mark.parametrize("content, msg", [
    (b"hello", "not a PLY file"),
    (b"ply\nformat binary_little_endian 1.0\nelement vertex 5\nproperty float x\n"
     b"property float y\nproperty float z\nend_header\n" + b"\0" * 12, "PLY truncated"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
     "no 'z' property"),
])
def test_bad_ply_named_with_problem(tmp_path, content, msg):
    f = tmp_path / "bad.ply"
    f.write_bytes(content)
    with pytest.raises(SemkpError, match=msg) as e:
        io.read_ply(f)
    assert str(f) in str(e.value)


def test_csv_round_trip_and_errors(tmp_path):
    kp = np.random.default_rng(0).normal(size=(6, 3))
    io.write_annotations(tmp_path / "a.csv", kp)
    np.testing.assert_array_equal(io.read_annotations(tmp_path / "a.csv", 6), kp)
    with pytest.raises(SemkpError, match="6 keypoint rows, the schema has 5"):
        io.read_annotations(tmp_path / "a.csv", 5)
    (tmp_path / "b.csv").write_text("1,2,3\n1,x,3\n")
    with pytest.raises(SemkpError, match="row 2 is not numeric"):
        io.read_annotations(tmp_path / "b.csv")
    with pytest.raises(SemkpError, match="annotation file missing"):
        io.read_annotations(tmp_path / "none.csv")


def _scan(n=50, m=6):
    rng = np.random.default_rng(0)
    p = rng.normal(size=(n, 3))
    return Scan(points=p, camera=rng.integers(0, 17, n), keypoint_index=np.arange(m) * 3,
                keypoints=p[np.arange(m) * 3], geodesic=rng.random((n, m)),
                normals=rng.normal(size=(n, 3)), curvature=rng.random(n), name="s")


def test_npz_has_the_original_fields_and_dtypes(tmp_path):
    s = _scan()
    io.write_npz(tmp_path / "s.npz", s, gaussian=np.exp(-s.geodesic))
    z = np.load(tmp_path / "s.npz")
    assert {k: z[k].dtype for k in z.files} == {k: np.dtype(v) for k, v in io.NPZ_FIELDS.items()}
    back = io.read_npz(tmp_path / "s.npz")
    np.testing.assert_array_equal(back.points, s.points)
    np.testing.assert_array_equal(back.geodesic, s.geodesic)
    np.testing.assert_array_equal(back.camera, s.camera)
    np.testing.assert_array_equal(back.keypoints, s.points[s.keypoint_index])


def test_npz_written_by_the_original_code_loads(tmp_path):
    """The original wrote with np.savez and these names (no semkp involved)."""
    n, m = 40, 6
    rng = np.random.default_rng(1)
    np.savez(tmp_path / "orig.npz", vertices=rng.random((n, 3)).astype(np.float32),
             normals=rng.random((n, 3)).astype(np.float32), labels=np.ones(n, np.uint32),
             curvature=rng.random(n).astype(np.float32),
             distance_on_the_manifold=rng.random((n, m)), gaussian_distance=rng.random((n, m)),
             indexes=np.arange(m, dtype=np.int64))
    s = io.read_npz(tmp_path / "orig.npz")
    assert s.n == n and s.m == m and s.name == "orig"


def test_corrupt_truncated_and_inconsistent_npz_name_the_fix(tmp_path):
    s = _scan()
    io.write_npz(tmp_path / "s.npz", s, gaussian=s.geodesic)
    data = (tmp_path / "s.npz").read_bytes()
    (tmp_path / "t.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(SemkpError, match=r"truncated or corrupt.*overwrite=true"):
        io.read_npz(tmp_path / "t.npz")
    np.savez(tmp_path / "c.npz", vertices=np.zeros((5, 3), np.float32), labels=np.zeros(4, np.uint32),
             distance_on_the_manifold=np.zeros((5, 1)), indexes=np.zeros(1, np.int64))
    with pytest.raises(SemkpError, match=r"labels is \(4,\), expected \(5,\)"):
        io.read_npz(tmp_path / "c.npz")


def test_atomic_write_leaves_nothing_on_error(tmp_path):
    with pytest.raises(RuntimeError):
        with io.atomic_path(tmp_path / "x.npz") as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("killed")
    assert list(tmp_path.iterdir()) == []
