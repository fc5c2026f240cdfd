"""semkp.preprocess: outputs equal to the reference computation, bad inputs refused."""
import subprocess
import sys

import numpy as np
import potpourri3d as pp3d
import pytest
from scipy.spatial import cKDTree

from semkp import io
from semkp.errors import SemkpError
from semkp.preprocess import preprocess_folder, preprocess_scan, subset_indices
from tests.conftest import sphere_points, write_raw_scan


def test_indices_and_distances_equal_nearest_point_search_and_potpourri3d(raw_root):
    s = preprocess_folder(raw_root, n_points=1500, progress=False)
    assert (s.done, s.skipped, s.failed) == (2, 0, [])
    for name in ("cow0", "cow1"):
        raw = io.read_ply(raw_root / "clouds" / f"{name}.ply")
        kp = io.read_annotations(raw_root / "annotations" / f"{name}.csv", 6)
        z = np.load(raw_root / "preprocessed_data" / f"{name}.npz")
        np.testing.assert_array_equal(z["vertices"], raw["points"])  # n == n_points: all, in order
        np.testing.assert_array_equal(z["labels"], raw["camera"])
        np.testing.assert_array_equal(z["indexes"], cKDTree(raw["points"]).query(kp)[1])
        solver = pp3d.PointCloudHeatSolver(raw["points"].astype(np.float64))
        ref = np.stack([solver.compute_distance(int(i)) for i in z["indexes"]], 1)
        np.testing.assert_array_equal(z["distance_on_the_manifold"], ref)
        d = z["distance_on_the_manifold"]
        np.testing.assert_allclose(z["gaussian_distance"], np.exp(-(10 * d / d.max(0)) ** 2))


def test_subset_and_padding():
    rng = np.random.default_rng(0)
    idx = subset_indices(100, 40, rng)
    assert len(np.unique(idx)) == 40 and np.all(np.diff(idx) > 0)
    pad = subset_indices(30, 50, rng)
    assert pad[:30].tolist() == list(range(30)) and pad.max() < 30 and len(pad) == 50


def test_smaller_scan_is_padded_by_repeated_points(tmp_path):
    p = sphere_points(800)
    write_raw_scan(tmp_path, "small", p, p[:6])
    preprocess_folder(tmp_path, n_points=1000, progress=False)
    s = io.read_npz(tmp_path / "preprocessed_data" / "small.npz")
    assert s.n == 1000 and np.isfinite(s.geodesic).all()


def test_up_to_date_outputs_are_skipped_and_overwrite_redoes(raw_root):
    preprocess_folder(raw_root, n_points=1500, progress=False)
    again = preprocess_folder(raw_root, n_points=1500, progress=False)
    assert (again.done, again.skipped) == (0, 2)
    redo = preprocess_folder(raw_root, n_points=1500, progress=False, overwrite=True)
    assert (redo.done, redo.skipped) == (2, 0)


def _bad(tmp_path, kind):
    """Write one bad scan of the given kind; return (file named in the message, message)."""
    p = sphere_points(500)
    ply, csv = tmp_path / "clouds" / "bad.ply", tmp_path / "annotations" / "bad.csv"
    if kind == "missing_csv":
        io.write_ply(ply, p)
        return csv, "annotation file missing"
    write_raw_scan(tmp_path, "bad", p, p[:6])
    if kind == "rows":
        io.write_annotations(csv, p[:5])
        return csv, "5 keypoint rows, the schema has 6"
    if kind == "non_numeric":
        csv.write_text("a,b,c\n" * 6)
        return csv, "row 1 is not numeric"
    if kind == "nan":
        q = p.copy(); q[3] = np.nan
        io.write_ply(ply, q)
        return ply, r"1 point\(s\) with NaN or inf"
    if kind == "empty":
        io.write_ply(ply, np.zeros((0, 3)))
        return ply, "cloud has 0 point"
    if kind == "one_point":
        io.write_ply(ply, p[:1])
        return ply, "cloud has 1 point"
    if kind == "far":
        io.write_annotations(csv, np.concatenate([p[:5], [[5.0, 5.0, 5.0]]]))
        return csv, "keypoint 5 is .* cm from every point"
    if kind == "unreadable":
        ply.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 100\n"
                        b"property float x\nproperty float y\nproperty float z\nend_header\n12")
        return ply, "PLY truncated"
    raise AssertionError(kind)


KINDS = ["missing_csv", "rows", "non_numeric", "nan", "empty", "one_point", "far", "unreadable"]


@pytest.mark.parametrize("kind", KINDS)
def test_bad_scan_names_file_and_problem_and_writes_nothing(tmp_path, kind):
    file, msg = _bad(tmp_path, kind)
    with pytest.raises(SemkpError, match=msg) as e:
        preprocess_scan(tmp_path / "clouds" / "bad.ply", tmp_path / "annotations" / "bad.csv",
                        tmp_path / "preprocessed_data" / "bad.npz", m=6, n_points=500)
    assert e.value.path == file
    assert not (tmp_path / "preprocessed_data").exists() or not any((tmp_path / "preprocessed_data").iterdir())


def test_folder_run_skips_the_bad_scan_writes_the_good_and_exits_nonzero(raw_root):
    _bad(raw_root, "far")
    r = subprocess.run([sys.executable, "-m", "semkp.preprocess", f"root={raw_root}",
                        "n_points=1500", "progress=false", "n_jobs=2"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 1
    failed = [l for l in r.stderr.splitlines() if l.startswith("FAILED")]
    assert len(failed) == 1 and "bad.csv: keypoint 5 is" in failed[0]
    assert "2 done, 0 skipped, 1 failed" in r.stdout
    assert sorted(p.name for p in (raw_root / "preprocessed_data").iterdir()) == ["cow0.npz", "cow1.npz"]


def test_cli_without_root_is_one_line_and_nonzero():
    r = subprocess.run([sys.executable, "-m", "semkp.preprocess"], capture_output=True, text=True)
    assert r.returncode == 1
    assert r.stderr.strip().splitlines() == ["error: preprocess needs root=DIR (a folder with clouds/ and annotations/)"]
