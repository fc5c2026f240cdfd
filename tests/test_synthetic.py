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
from semkp.cameras import CameraLayout
from semkp.synthetic import (draw_collection, ensure_synthetic, generate_dataset,
                             load_preset, parse_config, synthesize_scan)
from semkp.synthetic.body import build_body, place_in_rig, rig_transform
from semkp.synthetic.collection import collection_of
from semkp.synthetic.generate import draw_animal
from semkp.synthetic.params import mirror_animal
from semkp.synthetic.realism import scan_stats, summarize

N_REALISM = 8  # animals in the realism cohort (the benchmark measures 32)
LAYOUT = CameraLayout.default()


@pytest.fixture(scope="module")
def default_cfg():
    return load_preset("default")


@pytest.fixture(scope="module")
def cohort(default_cfg):
    """(config, collection, scans, stats) of a small 20000-point cohort."""
    g = default_cfg
    coll = draw_collection(g, "pytest")
    scans = [synthesize_scan(g, coll, i) for i in range(N_REALISM)]
    return g, coll, scans, [scan_stats(coll, s) for s in scans]


def tiny(**cohorts):
    """The tiny preset with the given cohorts (e.g. train=2)."""
    d = load_preset("tiny").to_dict()
    d["cohorts"] = cohorts
    return parse_config(d)


def common(cohort, key):
    return np.array([st.common[key] for st in cohort[3]])


# ------------------------------------------------------------------ realism (docs/RIG.md)
def test_scan_shape(cohort):
    g, _, scans, _ = cohort
    for s in scans:
        assert s.points.shape == (g.n_points, 3) and s.points.dtype == np.float32
        assert s.camera.shape == (g.n_points,)
        assert s.keypoints.shape == (6, 3)
        assert np.isfinite(s.points).all()


def test_camera_ids_are_the_real_rigs(cohort):
    # the real rig's ids (conf/cameras/rig17.yaml): top 9, right 0-4 and 10-12
    assert LAYOUT.rows["top"] == (9,)
    assert set(LAYOUT.side(range(17))[[0, 1, 2, 3, 4, 10, 11, 12]]) == {-1}
    assert set(LAYOUT.side(range(17))[[5, 6, 7, 8, 13, 14, 15, 16]]) == {1}
    seen = set()
    for s in cohort[2]:
        seen |= set(np.unique(s.camera).tolist())
    assert seen == set(range(17))  # a missing frame may drop one camera from one scan


def test_camera_shares(cohort):
    top, upper, lower = (common(cohort, k) for k in ("top_share", "upper_share", "lower_share"))
    # docs/RIG.md: the top camera ~1.7 %, upper side cameras 900..1200 of 20000, lower 1200..1600
    assert (top >= 0.008).all() and (top <= 0.03).all(), top
    assert 0.035 <= upper.mean() <= 0.07 and 0.05 <= lower.mean() <= 0.09, (upper, lower)
    assert lower.mean() > upper.mean()


def test_coverage_like_the_real_rig(cohort):
    """The real merged scan ends just below the leg tops, holds no head, and its side
    cameras stay on their own side (docs/RIG.md, the coverage table). Bounds a little
    wider than the 32-scan done-when ones: this cohort has 8 animals."""
    legs = common(cohort, "legtop_minus_p1z")
    assert 0.02 <= legs.mean() <= 0.11, legs
    below = common(cohort, "below_legtops")
    assert 0.0005 <= below.mean() <= 0.015, below
    assert common(cohort, "ahead_of_neck").mean() <= 0.008
    assert common(cohort, "behind_hip").mean() <= 0.008
    assert common(cohort, "own_side").mean() >= 0.985


def test_side_cameras_keep_their_half_of_the_race(cohort):
    """The mechanism on its own: each side camera's front end drops what lies beyond
    its depth threshold, the depth at which its calibrated optical axis reaches the
    race's centre plane (plus the lower rows' margin): a plane square to the axis."""
    g, coll, scans, _ = cohort
    m, depth = coll.calib.merged, coll.max_depth()
    for s in scans:
        p = s.points.astype(np.float64)
        for c in LAYOUT.side_cameras:
            q = (p[s.camera == c] - m.t[c]) @ m.R[c]        # calibrated camera frame
            if len(q) == 0:
                continue                                    # a missing frame
            # the threshold acts on the depth before the sensor's noise (a few mm at 1 m)
            assert (q[:, 2] <= depth[c] + 0.02).all()
            assert np.mean(q[:, 2] > depth[c]) < 0.05
        lower = np.isin(s.camera, [i for r in ("right_lower", "left_lower")
                                   for i in LAYOUT.rows[r]])
        side = LAYOUT.side(s.camera[lower])
        # the lower rows look level: their threshold is the centre plane plus their margin
        # (+- the build tilt)
        past = -side * (p[lower, 0] - g.rig.race_center_x)
        assert (past < coll.rig.depth_clamp_margin + 0.03).all()
        # the upper rows look down by upper_pitch: their plane leans with the axis, past
        # the centre above the height z_c where the axis crosses it (top of the back, a
        # raised head) and short of it below; 6 cm for the build's 1 deg / 1 cm per axis.
        # Checked on the points past the centre: on the own side, far along the race, a
        # camera's oblique view puts its plane a few cm off this section's line, and
        # the exact test of that plane is the one in the camera frame above
        upper = np.isin(s.camera, [i for r in ("right_upper", "left_upper") for i in LAYOUT.rows[r]])
        past = -LAYOUT.side(s.camera[upper]) * (p[upper, 0] - g.rig.race_center_x)
        z = p[upper, 2]
        pitch = np.radians(g.rig.upper_pitch)
        z_c = g.rig.upper_z - g.rig.side_x * np.tan(pitch)
        over = past > 0
        assert (past[over] < (z[over] - z_c) * np.tan(pitch + np.radians(3)) + 0.06).all()
        assert (past[z < z_c - 0.05] < 0.03).all()


def test_nothing_outside_the_crop_box(cohort):
    from semkp.synthetic.collection import scan_rig
    from semkp.synthetic.scene import race_box_mask
    g, coll, scans, _ = cohort
    # each scan's own crop ends (collection.scan_box_y), not the collection's
    rigs = [scan_rig(g, coll, i) for i in range(len(scans))]
    for s, rig in zip(scans, rigs):
        assert race_box_mask(s.points.astype(np.float64), rig).all()
    assert len({rig.box_y for rig in rigs}) == len(scans)


def test_bounding_box(cohort):
    ext = np.stack([st.common["extent"] for st in cohort[3]])
    # docs/RIG.md's real scan: 0.79 x 1.68 x 1.35 m, with its lower legs and head out of view
    lo, hi = np.array([0.55, 1.3, 0.8]), np.array([1.0, 1.8, 1.4])
    assert (ext >= lo).all() and (ext <= hi).all(), ext


def test_frame_of_rig(cohort):
    g, _, scans, stats = cohort
    assert all(st.frame_ok for st in stats)
    for s in scans:
        kp, xc = s.keypoints, g.rig.race_center_x
        assert -0.15 < kp[2, 2] < 0.35          # hip near the origin's height (top of back)
        centre = 0.5 * (s.points[:, 0].min() + s.points[:, 0].max())
        assert abs(centre - xc) < 0.1            # race centre line at x 0.85
        assert s.points[:, 2].max() < 0.6 and s.points[:, 2].min() > g.rig.floor_z
        assert np.mean(s.points[:, 2] < -0.75) < 0.01   # docs/RIG.md: 0.1 % below z -0.75


def test_nearest_neighbour_spacing(cohort):
    med = common(cohort, "nn_median")
    assert (med >= 0.004).all() and (med <= 0.010).all(), med


def test_keypoints_on_the_cloud(cohort):
    # On the seen surface: nearest point of the filtered cloud before downsampling
    # (an animal with an unseen keypoint is redrawn, see synthesize_scan).
    g = cohort[0]
    dense = np.stack([st.dense_snap for st in cohort[3]])
    assert dense.max() <= 0.03, dense
    snap = np.stack([st.snap for st in cohort[3]])
    assert np.median(snap) <= 0.01, snap
    for s in cohort[2]:
        d = np.linalg.norm(s.points[None].astype(np.float64) - s.keypoints[:, None], axis=2)
        assert d.min(axis=1).max() == 0.0  # every annotated keypoint is a vertex
        assert np.linalg.norm(s.keypoints - s.true_keypoints, axis=1).max() < 0.03


def test_registration_error_few_mm(cohort):
    s = summarize(cohort[3])
    assert 0.002 < s["registration_p50"] < 0.008
    assert 0.004 < s["registration_p95"] < 0.012


def test_keypoint_geometry_like_rig(cohort):
    s = summarize(cohort[3])
    assert 0.38 < s["leg_left_right"]["mean"] < 0.58
    assert 0.75 < s["leg_fore_hind"]["mean"] < 1.0
    assert 1.1 < s["hip_neck"]["mean"] < 1.45
    assert 0.55 < s["legs_below_hip_neck"]["mean"] < 0.9


# ------------------------------------------------------------------ data collections
def test_collections_differ_in_every_parameter(default_cfg):
    g = default_cfg
    a, a2, b = draw_collection(g, "train"), draw_collection(g, "train"), draw_collection(g, "test")
    assert a.drawn == a2.drawn
    np.testing.assert_array_equal(a.calib.merged.R, a2.calib.merged.R)
    for key in ("lower_z", "box_y", "noise_scale", "hole_scale", "flying_scale",
                "missing_frame_probability", "size_shift", "hump_probability",
                "tail_probability", "posture"):
        assert a.drawn[key] != b.drawn[key], key
    for rig in ("true", "merged"):
        assert not np.allclose(getattr(a.calib, rig).t, getattr(b.calib, rig).t)
    # the designed rig is the same but for the lower rows' height of each build
    upper = a.calib.nominal.row != 0
    np.testing.assert_allclose(a.calib.nominal.t[upper], b.calib.nominal.t[upper])


def test_lower_rows_follow_the_herd(default_cfg):
    """The crew sets the lower rows for the collection's herd: with lower_z_follow f
    every pose of each lower-row camera (designed, built, calibrated, kicked) is raised
    by f times the shift of the herd's mean leg-top height (hip height x withers ratio
    minus chest depth), and nothing else moves; the other draws stay as they were."""
    import dataclasses
    from semkp.synthetic.collection import herd_leg_top
    g = default_cfg
    still = dataclasses.replace(g, collection=dataclasses.replace(g.collection, lower_z_follow=0.0))
    half = dataclasses.replace(g, collection=dataclasses.replace(g.collection, lower_z_follow=0.5))
    a0, a1 = draw_collection(still, "train"), draw_collection(half, "train")
    a = a1.animal
    expect = 0.5 * ((a.hip_height[0] * a.withers_ratio[0] - a.chest_depth[0])
                    - (g.animal.hip_height[0] * g.animal.withers_ratio[0] - g.animal.chest_depth[0]))
    assert abs(expect) > 1e-3                      # the train herd is drawn off the design
    assert a1.drawn["lower_z_follow"] == pytest.approx(expect, abs=1e-12)
    assert herd_leg_top(a) - herd_leg_top(g.animal) == pytest.approx(2 * expect, abs=1e-12)
    lower = a0.calib.nominal.row == 0
    dz = np.where(lower, expect, 0.0)
    for pose in ("nominal", "true", "merged"):
        t0, t1 = getattr(a0.calib, pose).t, getattr(a1.calib, pose).t
        np.testing.assert_allclose(t1 - t0, np.stack([0 * dz, 0 * dz, dz], 1), atol=1e-12)
        np.testing.assert_array_equal(getattr(a1.calib, pose).R, getattr(a0.calib, pose).R)
    np.testing.assert_allclose(a1.calib.kicked_t[:, 2] - a0.calib.kicked_t[:, 2], dz, atol=1e-12)
    assert a1.rig.lower_z == pytest.approx(a0.rig.lower_z + expect, abs=1e-12)
    assert a1.drawn["size_shift"] == a0.drawn["size_shift"]


def _angle_deg(Ra, Rb):
    return np.degrees(np.arccos(np.clip((np.einsum("kij,kij->k", Ra, Rb) - 1) / 2, -1, 1)))


def test_rig_build_then_calibration_residual(default_cfg):
    """A collection moves its cameras by centimetres and degrees (the rebuild); the
    merge uses calibrated poses off the true ones by the residual only."""
    g = default_cfg
    c, co = draw_collection(g, "train").calib, g.collection
    build = np.linalg.norm(c.true.t - c.nominal.t, axis=1)
    assert 0.3 * co.build_translation < build.mean() < 3 * co.build_translation
    assert 0.3 * co.build_rotation < _angle_deg(c.true.R, c.nominal.R).mean() < 3 * co.build_rotation
    resid = np.linalg.norm(c.merged.t - c.true.t, axis=1)
    assert resid.max() < 6 * co.residual_translation and resid.mean() > 0.3 * co.residual_translation
    assert _angle_deg(c.merged.R, c.true.R).max() < 6 * co.residual_rotation
    # a surface point seen by camera k lands where its calibrated pose puts it:
    p = np.array([0.6, 0.3, -0.2])
    for k in range(17):
        q = c.true.R[k].T @ (p - c.true.t[k])
        moved = c.merged.R[k] @ q + c.merged.t[k]
        err = np.linalg.norm(moved - p)
        bound = np.linalg.norm(c.merged.t[k] - c.true.t[k]) + np.radians(
            _angle_deg(c.merged.R[k:k + 1], c.true.R[k:k + 1])[0]) * np.linalg.norm(q) * 1.01
        assert err <= bound + 1e-9


def test_kicked_camera_renders_from_its_kicked_pose(default_cfg):
    d = default_cfg.to_dict()
    d["collection"].update(kick_probability=1.0, kick_onset=5)
    g = parse_config(d)
    c = draw_collection(g, "kick").calib
    assert (c.kick_from >= 0).all() and (c.kick_from < 5).all()
    k = int(np.argmax(c.kick_from))
    before, after = c.render_pose(k, int(c.kick_from[k]) - 1), c.render_pose(k, int(c.kick_from[k]))
    np.testing.assert_array_equal(before[1], c.true.t[k])
    np.testing.assert_array_equal(after[1], c.kicked_t[k])
    assert np.linalg.norm(c.kicked_t[k] - c.true.t[k]) > 0


def test_many_collections_per_cohort(default_cfg):
    d = default_cfg.to_dict()
    d["collection"]["scans_per_collection"] = 3
    g = parse_config(d)
    assert [collection_of(g, i) for i in range(7)] == [0, 0, 0, 1, 1, 1, 2]
    assert draw_collection(g, "train", 0).drawn != draw_collection(g, "train", 1).drawn


# ------------------------------------------------------------------ mirror, seeds
@pytest.mark.parametrize("index", range(5))
def test_mirror_permutes_keypoints(default_cfg, index):
    g = default_cfg
    r = g.rig
    p, _ = draw_animal(g, draw_collection(g, "mirror"), index)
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
    one = synthesize_scan(g, draw_collection(g, "train"), 1)
    from semkp import io
    ply = io.read_ply(a / "train" / "clouds" / "train_0001.ply")
    np.testing.assert_array_equal(ply["points"], one.points)
    np.testing.assert_array_equal(ply["camera"], one.camera)
    # Another seed gives other scans.
    d = g.to_dict()
    d["seed"] = 1
    g1 = parse_config(d)
    other = synthesize_scan(g1, draw_collection(g1, "train"), 1)
    assert not np.array_equal(other.points, one.points)


def test_rig_layout(default_cfg):
    from semkp.synthetic.rig import nominal_rig
    r = default_cfg.rig
    rig = nominal_rig(r, LAYOUT)
    assert rig.R.shape == (17, 3, 3)
    np.testing.assert_allclose(np.einsum("kji,kjl->kil", rig.R, rig.R), np.tile(np.eye(3), (17, 1, 1)),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rig.R), 1.0)
    np.testing.assert_array_equal(rig.side, LAYOUT.side(range(17)))
    np.testing.assert_array_equal(rig.row, LAYOUT.row(range(17)))
    side = LAYOUT.side_cameras
    # side cameras look across the race toward its centre; the top one looks down
    fwd = rig.R[:, :, 2]
    assert (np.sign(fwd[side, 0]) == -rig.side[side]).all()
    assert fwd[9, 2] < -0.99
    row = list(LAYOUT.rows["right_lower"])
    assert np.allclose(np.diff(rig.t[row, 1]), r.camera_spacing) and 0.35 <= r.camera_spacing <= 0.45
    pitch = np.degrees(np.arcsin(-fwd[:, 2]))
    assert np.allclose(pitch[row], r.lower_pitch)
    assert np.allclose(pitch[list(LAYOUT.rows["left_upper"])], r.upper_pitch)


def test_bad_camera_layout():
    d = load_preset("tiny").to_dict()
    d["cameras"]["top"] = [9, 3]
    with pytest.raises(SemkpError, match="camera id 3 is listed twice"):
        parse_config(d)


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
    assert set(np.unique(scan.camera)) <= set(range(17))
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
