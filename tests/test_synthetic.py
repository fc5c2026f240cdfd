"""Realism and contract checks of the synthetic data generator (issue 3).

The realism checks run on a small in-memory cohort of 20000-point scans (a few
seconds); the file-level checks on the tiny preset with a couple of scans.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from semkp.errors import SemkpError
from semkp.scan import CATTLE
from semkp.synthetic import (cohort_calibration, ensure_synthetic, generate_dataset,
                             load_preset, parse_config, synthesize_scan)
from semkp.synthetic.body import build_body, place_in_rig, rig_transform
from semkp.synthetic.generate import draw_animal
from semkp.synthetic.params import mirror_animal
from semkp.synthetic.realism import scan_stats, summarize
from semkp.synthetic.rig import N_CAMERAS, TOP_CAMERA

N_REALISM = 6  # animals in the realism cohort (the benchmark measures 32)


@pytest.fixture(scope="module")
def default_cfg():
    return load_preset("default")


@pytest.fixture(scope="module")
def cohort(default_cfg):
    """(config, calibration, scans, stats) of a small 20000-point cohort."""
    g = default_cfg
    cal = cohort_calibration(g.rig, g.seed, "pytest")
    scans = [synthesize_scan(g, cal, "pytest", i) for i in range(N_REALISM)]
    return g, cal, scans, [scan_stats(g, cal, s) for s in scans]


def tiny(**cohorts):
    """The tiny preset with the given cohorts (e.g. train=2)."""
    d = load_preset("tiny").to_dict()
    d["cohorts"] = cohorts
    return parse_config(d)


# ------------------------------------------------------------------ realism (RIG.md)
def test_scan_shape(cohort):
    g, _, scans, _ = cohort
    for s in scans:
        assert s.points.shape == (g.n_points, 3) and s.points.dtype == np.float32
        assert s.camera.shape == (g.n_points,)
        assert s.keypoints.shape == (6, 3)
        assert np.isfinite(s.points).all()


def test_all_17_cameras_present(cohort):
    for s in cohort[2]:
        assert set(np.unique(s.camera)) == set(range(N_CAMERAS))


def test_camera_shares(cohort):
    shares = np.stack([st.shares for st in cohort[3]])
    top = shares[:, TOP_CAMERA]
    assert (top >= 0.01).all() and (top <= 0.03).all(), top
    side = shares[:, :TOP_CAMERA]
    # RIG.md: side cameras hold 4.5..8 % each; per camera over the cohort 3-9 %.
    mean = side.mean(axis=0)
    assert (mean >= 0.03).all() and (mean <= 0.09).all(), mean
    # A single scan of a small animal puts up to ~11 % on a middle lower camera.
    assert side.min() >= 0.02 and side.max() <= 0.12, (side.min(), side.max())
    lower = side[:, [0, 1, 2, 3, 8, 9, 10, 11]].mean()
    upper = side[:, [4, 5, 6, 7, 12, 13, 14, 15]].mean()
    assert lower > upper  # RIG.md: lower cameras 1200..1600 points, upper 900..1200


def test_side_cameras_see_their_own_side(cohort):
    own = np.stack([st.own_side for st in cohort[3]])[:, :TOP_CAMERA]
    # Only the far legs, seen through the gap under the belly, lie on the other side.
    assert own.min() >= 0.80, own.min()
    assert own.mean() >= 0.95, own.mean()


def test_bounding_box(cohort):
    ext = np.stack([st.extent for st in cohort[3]])
    lo, hi = np.array([0.6, 1.4, 1.1]), np.array([1.0, 2.3, 1.6])
    mean = ext.mean(axis=0)
    assert (mean >= lo).all() and (mean <= hi).all(), mean
    # Per scan: the narrowest animals of the RIG.md rib widths (0.55 m) stand a little
    # under 0.6 m in x; the shortest (1.14 m hips) come close to 1.1 m in z.
    assert (ext >= lo - [0.06, 0.0, 0.05]).all() and (ext <= hi).all(), ext


def test_frame_of_rig(cohort):
    g, _, scans, stats = cohort
    assert all(st.frame_ok for st in stats)
    for s in scans:
        kp, xc = s.keypoints, g.rig.race_center_x
        assert -0.15 < kp[2, 2] < 0.35          # hip near the origin's height (top of back)
        assert abs(np.median(s.points[:, 0]) - xc) < 0.1  # race centre line at x 0.85
        assert s.points[:, 2].max() < 0.6 and s.points[:, 2].min() > g.rig.floor_z
        # lower legs mostly outside the views: little below z -0.8
        assert np.mean(s.points[:, 2] < -0.8) < 0.03


def test_nearest_neighbour_spacing(cohort):
    med = np.array([st.nn_median for st in cohort[3]])
    assert (med >= 0.004).all() and (med <= 0.010).all(), med


def test_keypoints_on_the_cloud(cohort):
    # On the seen surface: nearest point of the filtered cloud before downsampling
    # (an animal with an unseen keypoint is redrawn, see synthesize_scan).
    g = cohort[0]
    dense = np.stack([st.dense_snap for st in cohort[3]])
    assert dense.max() <= g.filter.max_keypoint_gap, dense
    # The annotation is the cloud point nearest to the true keypoint, kept in the scan.
    snap = np.stack([st.snap for st in cohort[3]])
    assert snap.max() <= g.filter.max_keypoint_gap <= 0.02, snap
    for s in cohort[2]:
        d = np.linalg.norm(s.points[None].astype(np.float64) - s.keypoints[:, None], axis=2)
        assert d.min(axis=1).max() == 0.0  # every annotated keypoint is a vertex
        assert np.linalg.norm(s.keypoints - s.true_keypoints, axis=1).max() < 0.02


def test_registration_error_few_mm(cohort):
    s = summarize(cohort[3])
    assert 0.002 < s["registration_p50"] < 0.008
    assert 0.004 < s["registration_p95"] < 0.012


def test_keypoint_geometry_like_rig(cohort):
    s = summarize(cohort[3])
    assert 0.38 < s["leg_top_left_right"][1] < 0.58
    assert 0.75 < s["leg_top_fore_hind"][1] < 1.0
    assert 1.1 < s["hip_neck"][1] < 1.45
    assert 0.55 < s["leg_top_below_hip_neck"][1] < 0.9


# ------------------------------------------------------------------ mirror, seeds
@pytest.mark.parametrize("index", range(5))
def test_mirror_permutes_keypoints(default_cfg, index):
    g = default_cfg
    r = g.rig
    p, _ = draw_animal(g, "mirror", index)
    q = mirror_animal(p)

    def keypoints(a):
        T = rig_transform(a, r.race_center_x, r.floor_z, r.animal_y)
        return place_in_rig(build_body(a), T).keypoints

    k, kq = keypoints(p), keypoints(q)
    mirrored = k.copy()
    mirrored[:, 0] = 2 * r.race_center_x - mirrored[:, 0]
    np.testing.assert_allclose(kq, mirrored[list(CATTLE.flip_permutation)], atol=1e-9)
    assert mirror_animal(q) == p


def test_same_seed_same_bytes(tmp_path):
    g = tiny(train=2, test=1)
    a = generate_dataset(g, tmp_path / "a", progress=False, log=lambda s: None)
    b = generate_dataset(g, tmp_path / "b", progress=False, log=lambda s: None)
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert any(f.suffix == ".npz" for f in files) and any(f.suffix == ".ply" for f in files)
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for f in files:
        assert (a / f).read_bytes() == (b / f).read_bytes(), f
    # Each scan depends on (seed, cohort, index) only: alone it is the same scan.
    cal = cohort_calibration(g.rig, g.seed, "train")
    one = synthesize_scan(g, cal, "train", 1)
    from semkp import io
    ply = io.read_ply(a / "train" / "clouds" / "train_0001.ply")
    np.testing.assert_array_equal(ply["points"], one.points)
    np.testing.assert_array_equal(ply["camera"], one.camera)
    # Another seed gives other scans.
    d = g.to_dict()
    d["seed"] = 1
    other = synthesize_scan(parse_config(d), cohort_calibration(g.rig, 1, "train"), "train", 1)
    assert not np.array_equal(other.points, one.points)


def test_cohorts_have_their_own_calibration(default_cfg):
    r = default_cfg.rig
    a, a2 = cohort_calibration(r, 0, "train"), cohort_calibration(r, 0, "train")
    b = cohort_calibration(r, 0, "test")
    np.testing.assert_array_equal(a.true.R, a2.true.R)
    np.testing.assert_array_equal(a.nominal.t, b.nominal.t)
    assert not np.allclose(a.true.t, b.true.t) and not np.allclose(a.true.R, b.true.R)
    # the perturbation is small: millimetres and tenths of a degree
    dt = np.linalg.norm(a.true.t - a.nominal.t, axis=1)
    assert dt.max() < 0.02 and dt.mean() > 0.0005
    angle = np.degrees(np.arccos(np.clip(
        (np.einsum("kij,kij->k", a.true.R, a.nominal.R) - 1) / 2, -1, 1)))
    assert angle.max() < 1.5 and angle.mean() > 0.02


def test_rig_layout(default_cfg):
    from semkp.synthetic.rig import nominal_rig
    r = default_cfg.rig
    rig = nominal_rig(r)
    assert rig.R.shape == (17, 3, 3)
    np.testing.assert_allclose(np.einsum("kji,kjl->kil", rig.R, rig.R), np.tile(np.eye(3), (17, 1, 1)),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rig.R), 1.0)
    assert (rig.side[:8] == -1).all() and (rig.side[8:16] == 1).all() and rig.side[16] == 0
    # side cameras look across the race toward its centre; the top one looks down
    fwd = rig.R[:, :, 2]
    assert (np.sign(fwd[:16, 0]) == -rig.side[:16]).all()
    assert fwd[16, 2] < -0.99
    spacing = np.diff(rig.t[:4, 1])
    assert np.allclose(spacing, r.camera_spacing) and 0.35 <= r.camera_spacing <= 0.45
    pitch = np.degrees(np.arcsin(-fwd[:16, 2]))
    assert np.allclose(pitch[[0, 1, 2, 3]], r.lower_pitch) and 20 <= pitch[4] <= 30


# ------------------------------------------------------------------ config, cache, CLI
@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(bogus=1), "unknown key bogus"),
    (lambda d: d["sensor"].pop("width"), "missing key sensor.width"),
    (lambda d: d["sensor"].update(width="wide"), "sensor.width must be an integer"),
    (lambda d: d["animal"].update(hip_height=[1.3, 1.5, 1.1]), "animal.hip_height"),
    (lambda d: d.update(cohorts={"train": -1}), "cohorts.train"),
    (lambda d: d.update(cohorts={"../x": 1}), "cohort name"),
    (lambda d: d["filter"].update(max_points=10), "filter.max_points"),
])
def test_bad_config_raises(change, message):
    d = load_preset("tiny").to_dict()
    change(d)
    with pytest.raises(SemkpError, match=message.replace(".", r"\.").replace("(", r"\(")):
        parse_config(d)


def test_tiny_preset():
    g = load_preset("tiny")
    assert g.n_points == 2048 and dict(g.cohorts) == {"train": 8, "test": 4}
    assert load_preset("default").digest() != g.digest()
    with pytest.raises(SemkpError, match="no synthetic preset"):
        load_preset("nope")


def test_ensure_synthetic_generates_once(tmp_path, monkeypatch):
    g = tiny(train=2, test=1)
    root = ensure_synthetic(g, tmp_path, progress=False, log=lambda s: None)
    assert root == tmp_path / g.digest()
    for cohort, n in (("train", 2), ("test", 1)):
        for sub, ext in (("clouds", "ply"), ("annotations", "csv"), ("preprocessed_data", "npz")):
            assert len(list((root / cohort / sub).glob(f"*.{ext}"))) == n
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no partial left
    stamp = (root / "train" / "clouds" / "train_0000.ply").stat().st_mtime_ns

    import semkp.synthetic.cache as cache
    monkeypatch.setattr(cache, "generate_dataset", lambda *a, **k: pytest.fail("regenerated"))
    assert ensure_synthetic(g.to_dict(), tmp_path, progress=False) == root
    assert (root / "train" / "clouds" / "train_0000.ply").stat().st_mtime_ns == stamp


def test_killed_generation_never_looks_complete(tmp_path, monkeypatch):
    import semkp.synthetic.cache as cache
    g = tiny(train=1)

    def dies(cfg, root, **kw):
        (root / "train" / "clouds").mkdir(parents=True)
        raise KeyboardInterrupt

    monkeypatch.setattr(cache, "generate_dataset", dies)
    with pytest.raises(KeyboardInterrupt):
        ensure_synthetic(g, tmp_path, progress=False, log=lambda s: None)
    assert not (tmp_path / g.digest()).exists()
    # what it wrote stays, under this process's partial name, for the next call to resume
    assert [p.name for p in tmp_path.iterdir()] == [f".{g.digest()}.partial-{os.getpid()}"]


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_killed_generation_is_resumed_to_the_same_bytes(tmp_path):
    """A generation killed after a scan and a half goes on from the scans it finished
    (kept, not redone), drops its dead writer's temp files and ends with the bytes of an
    uninterrupted run; dead partial folders of other configs are removed."""
    g = tiny(train=2, test=1)
    fresh = ensure_synthetic(g, tmp_path / "fresh", progress=False, log=lambda s: None)
    cache = tmp_path / "killed"
    partial = cache / f".{g.digest()}.partial-{_dead_pid()}"
    shutil.copytree(fresh, partial)
    (partial / "synthetic.json").unlink()                          # never finished
    shutil.rmtree(partial / "test")                                # never started
    for sub in ("clouds", "annotations", "preprocessed_data"):     # the second scan died half-way
        for f in (partial / "train" / sub).glob("train_0001.*"):
            f.unlink()
    (partial / "train" / "preprocessed_data" / "train_0000.npz").unlink()
    stale = partial / "train" / "clouds" / f".train_0001.{_dead_pid()}.x1y2.tmp.ply"
    stale.write_bytes(b"ply\nhalf")
    other = cache / f".0123456789abcdef.partial-{_dead_pid()}"
    other.mkdir()
    kept = partial / "train" / "clouds" / "train_0000.ply"
    os.utime(kept, ns=(1, 1))                                       # proof it is not rewritten

    lines = []
    root = ensure_synthetic(g, cache, progress=False, log=lines.append)
    assert "resuming a killed generation" in lines[0]
    assert (root / "train" / "clouds" / "train_0000.ply").stat().st_mtime_ns == 1
    assert sorted(p.name for p in cache.iterdir()) == [g.digest()]  # no partial folder left
    files = sorted(p.relative_to(fresh) for p in fresh.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(root) for p in root.rglob("*") if p.is_file())
    for f in files:
        assert (fresh / f).read_bytes() == (root / f).read_bytes(), f


def test_cli(tmp_path, capsys):
    from hydra import compose, initialize_config_dir
    from semkp.synthesize import main
    from semkp.synthetic.config import CONF_DIR

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("synthesize", overrides=[
            f"out={tmp_path / 'out'}", "synthetic=tiny", "synthetic.cohorts={train: 1}",
            "~synthetic.cohorts.test",
            "render=true", "progress=false"])
        bad = compose("synthesize", overrides=[f"out={tmp_path / 'bad'}", "synthetic=tiny",
                                               "synthetic.sensor.width=3"])
    assert main(cfg) == 0
    assert not (tmp_path / "out" / "test").exists()
    out = tmp_path / "out" / "train"
    assert (out / "clouds" / "train_0000.ply").is_file()
    assert (out / "preprocessed_data" / "train_0000.npz").is_file()
    png = (out / "renders" / "train_0000.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(bad) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("error: synthetic config: sensor.width/height")
    assert not (tmp_path / "bad").exists()


def test_preprocessed_scan_reads_back(tmp_path):
    from semkp import io
    g = tiny(train=1)
    root = generate_dataset(g, tmp_path, progress=False, log=lambda s: None)
    scan = io.read_npz(root / "train" / "preprocessed_data" / "train_0000.npz")
    assert scan.points.shape == (2048, 3) and scan.geodesic.shape == (2048, 6)
    assert set(np.unique(scan.camera)) <= set(range(N_CAMERAS))
    ann = io.read_annotations(root / "train" / "annotations" / "train_0000.csv", 6)
    np.testing.assert_array_equal(scan.keypoints, ann.astype(np.float32))  # snapped exactly


@pytest.mark.slow
def test_parallel_jobs_same_files(tmp_path):
    g = tiny(train=3)
    a = generate_dataset(g, tmp_path / "a", n_jobs=1, progress=False, log=lambda s: None)
    b = generate_dataset(g, tmp_path / "b", n_jobs=2, progress=False, log=lambda s: None)
    for f in sorted(a.rglob("*")):
        if f.is_file():
            assert f.read_bytes() == (b / f.relative_to(a)).read_bytes(), f
