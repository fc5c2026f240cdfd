"""semkp.augment: the paper's augmentations, the target update, and their config."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from semkp import augment as A
from semkp.errors import SemkpError
from semkp.geodesic import rbf
from semkp.scan import CATTLE, Scan

CONF = Path(__file__).resolve().parents[1] / "conf"
PERM = list(CATTLE.flip_permutation)
ALL = {p: {"enabled": True} for p in A.PARTS}


def make_scan(n: int = 300, cameras: int = 4, seed: int = 0) -> Scan:
    """An ellipsoid-ish cloud with camera ids, 6 keypoint vertices and a geodesic that
    is 1.2 x the Euclidean distance (so Dg >= |p - k|, as for a real surface)."""
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    p = (p / np.linalg.norm(p, axis=1, keepdims=True) * [0.4, 0.9, 0.6] + [0.85, 0.3, -0.3])
    kpi = rng.choice(n, 6, replace=False)
    geo = 1.2 * np.linalg.norm(p[:, None] - p[kpi][None], axis=2)
    normals = rng.normal(size=(n, 3))
    return Scan(points=p, camera=rng.integers(0, cameras, n), keypoint_index=kpi,
                keypoints=p[kpi], geodesic=geo, normals=normals / np.linalg.norm(normals, axis=1, keepdims=True),
                curvature=rng.random(n), name="toy")


@pytest.fixture
def scan():
    return make_scan()


REF = {"form": "reference", "eps": 10.0}
PAPER = {"form": "paper", "eps": 10.0}


# ----------------------------------------------------------------------------- neutral
@pytest.mark.parametrize("tcfg", [REF, PAPER])
def test_neutral_params_change_nothing(scan, tcfg):
    out, t = A.apply(scan, A.AugmentParams.identity(), tcfg)
    assert np.array_equal(out.points, scan.points)
    assert np.array_equal(out.keypoint_index, scan.keypoint_index)
    assert np.array_equal(out.geodesic, scan.geodesic)
    assert t.shape == (scan.n, scan.m) and t.dtype == np.float32 and t.flags.c_contiguous
    np.testing.assert_allclose(t, rbf(scan.geodesic, **tcfg), atol=1e-6)
    np.testing.assert_array_equal(t, A.compute_targets(scan, tcfg))


def test_aug_none_draws_neutral_params(scan):
    p = A.sample_params(np.random.default_rng(0), None, np.unique(scan.camera))
    assert p.matrix().tolist() == np.eye(3).tolist() and not p.has_calibration() and not p.dropped
    out, t = A.apply(scan, p, REF)
    assert np.array_equal(out.points, scan.points)
    np.testing.assert_array_equal(t, A.compute_targets(scan, REF))


# ----------------------------------------------------------------------------- matrices
def test_matrices_are_the_papers():
    x, y, z, h = 0.3, -0.7, 0.2, 0.25
    v = np.array([x, y, z])
    assert np.allclose(A.scale_matrix([1.1, 0.9, 1.2]), np.diag([1.1, 0.9, 1.2]))
    assert np.allclose(A.flip_matrix(True) @ v, [-x, y, z])
    assert np.allclose(A.flip_matrix(False), np.eye(3))
    assert np.allclose(A.shear_side_matrix(h) @ v, [x, y + h * x, z])      # y' = y + h_s x
    assert np.allclose(A.shear_forward_matrix(h) @ v, [x, y + h * z, z])   # y' = y + h_f z
    p = A.AugmentParams(scale=np.array([1.1, 0.9, 1.2]), flip=True, h_side=0.2, h_forward=-0.1)
    expect = (np.diag([1.1, 0.9, 1.2]) @ np.diag([-1, 1, 1])
              @ np.array([[1, 0, 0], [0.2, 1, 0], [0, 0, 1]])
              @ np.array([[1, 0, 0], [0, 1, -0.1], [0, 0, 1]]))
    assert np.allclose(p.matrix(), expect)  # T = T_scale T_flip T_shear_side T_shear_forward


def test_rodrigues_matches_scipy():
    rv = np.random.default_rng(0).normal(size=(17, 3)) * 0.5
    rv[3] = 0.0
    assert np.allclose(A.rodrigues(rv), Rotation.from_rotvec(rv).as_matrix(), atol=1e-12)


def test_points_move_by_T_about_the_centroid(scan):
    p = A.AugmentParams(scale=np.array([1.1, 0.95, 1.05]), h_side=0.2, h_forward=-0.15)
    out, _ = A.apply(scan, p, REF)
    g = scan.points.astype(np.float64).mean(axis=0)
    expect = (scan.points - g) @ p.matrix().T + g
    np.testing.assert_allclose(out.points, expect, atol=1e-5)
    np.testing.assert_allclose(out.keypoints, (scan.keypoints - g) @ p.matrix().T + g, atol=1e-5)
    # normals: inverse transpose, unit length, still perpendicular to moved tangents
    n = scan.normals @ np.linalg.inv(p.matrix())
    np.testing.assert_allclose(out.normals, n / np.linalg.norm(n, axis=1, keepdims=True), atol=1e-5)


# ----------------------------------------------------------------------------- target update
def test_target_update_hand_computed_4_points():
    """Keypoint at vertex 0 = origin; Dg* = Dg + |T d| - |d| with d = p_i - p_0.
    T = diag(2,1,1) . shear_side(0.5) . shear_forward(0.25):
      p1 = (1,0,0): T d = (2, 0.5, 0)   -> |T d| = sqrt(4.25),   Dg* = 1.5 + sqrt(4.25) - 1
      p2 = (0,1,0): T d = (0, 1, 0)     -> |T d| = 1,            Dg* = 1.2
      p3 = (0,0,1): T d = (0, 0.25, 1)  -> |T d| = sqrt(1.0625), Dg* = 2.0 + sqrt(1.0625) - 1
    """
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    dg = np.array([[0.0], [1.5], [1.2], [2.0]])
    s = Scan(points=pts, camera=np.zeros(4), keypoint_index=[0], keypoints=pts[:1], geodesic=dg)
    p = A.AugmentParams(scale=np.array([2.0, 1.0, 1.0]), h_side=0.5, h_forward=0.25)
    out, t = A.apply(s, p, PAPER)
    want = np.array([0.0, 1.5 + math.sqrt(4.25) - 1, 1.2, 2.0 + math.sqrt(1.0625) - 1])
    np.testing.assert_allclose(out.geodesic[:, 0], want, atol=1e-6)
    np.testing.assert_allclose(t[:, 0], np.exp(-10 * want ** 2), atol=1e-6)  # paper: exp(-eps d^2)
    np.testing.assert_allclose(A.target_update(pts, pts[:1], p.matrix())[0], want - dg[:, 0], atol=1e-6)


def test_target_update_uses_the_keypoint_vertex(scan):
    """k_j is the keypoint's vertex: Dg*(k_j) stays 0 even where the annotated coordinate
    lies off the cloud."""
    s = scan.replace(keypoints=scan.keypoints + 0.03)
    p = A.AugmentParams(scale=np.array([1.2, 0.8, 1.1]), h_side=0.3, h_forward=0.2)
    out, t = A.apply(s, p, REF)
    j = np.arange(s.m)
    assert np.all(out.geodesic[s.keypoint_index, j] == 0.0)
    assert np.all(t[s.keypoint_index, j] == 1.0)
    # and the update equals the formula with the vertex as k_j
    q = s.points.astype(np.float64)
    d = q[:, None] - q[s.keypoint_index][None]
    T = p.matrix()
    upd = np.linalg.norm(d @ T.T, axis=2) - np.linalg.norm(d, axis=2)
    np.testing.assert_allclose(out.geodesic, np.maximum(s.geodesic + upd, 0), atol=1e-5)


def test_target_update_general_T_matches_dense():
    rng = np.random.default_rng(3)
    p, k = rng.normal(size=(500, 3)), rng.normal(size=(6, 3))
    T = rng.normal(size=(3, 3))
    d = p[:, None] - k[None]
    want = np.linalg.norm(d @ T.T, axis=2) - np.linalg.norm(d, axis=2)
    np.testing.assert_allclose(A.target_update(p, k, T).T, want, atol=2e-5)


# ----------------------------------------------------------------------------- flip
@pytest.mark.parametrize("tcfg", [REF, PAPER])
def test_flip_permutes_columns_like_the_mirrored_cloud(scan, tcfg):
    out, t = A.apply(scan, A.AugmentParams(flip=True, flip_permutation=tuple(PERM)), tcfg)
    mirrored = scan.replace(points=scan.points * [-1, 1, 1], keypoints=scan.keypoints * [-1, 1, 1])
    _, t0 = A.apply(mirrored, None, tcfg)  # no flip, on the mirrored cloud
    for j in range(scan.m):
        np.testing.assert_array_equal(t[:, j], t0[:, PERM[j]])
    # the same cloud as mirroring x (up to the pivot's translation)
    off = out.points - mirrored.points
    np.testing.assert_allclose(off, np.broadcast_to(off[0], off.shape), atol=1e-5)
    assert np.array_equal(out.keypoint_index, scan.keypoint_index[PERM])


def test_flip_twice_is_identity(scan):
    p = A.AugmentParams(flip=True, flip_permutation=tuple(PERM))
    once, _ = A.apply(scan, p, REF)
    twice, t = A.apply(once, p, REF)
    np.testing.assert_allclose(twice.points, scan.points, atol=1e-6)
    np.testing.assert_allclose(twice.keypoints, scan.keypoints, atol=1e-6)
    np.testing.assert_allclose(twice.normals, scan.normals, atol=1e-6)
    assert np.array_equal(twice.keypoint_index, scan.keypoint_index)
    assert np.array_equal(twice.geodesic, scan.geodesic)
    np.testing.assert_array_equal(t, A.compute_targets(scan, REF))


def test_flip_needs_a_permutation(scan):
    with pytest.raises(SemkpError, match="flip permutation"):
        A.apply(scan, A.AugmentParams(flip=True), REF)


# ----------------------------------------------------------------------------- dropout
def test_dropout_removes_exactly_the_chosen_cameras(scan):
    out, t = A.apply(scan, A.AugmentParams(dropped=(1, 3)), REF)
    keep = ~np.isin(scan.camera, [1, 3])
    assert np.array_equal(out.points, scan.points[keep])
    assert np.array_equal(out.camera, scan.camera[keep])
    assert set(np.unique(out.camera)) == set(np.unique(scan.camera)) - {1, 3}
    np.testing.assert_array_equal(t, A.compute_targets(scan, REF)[keep])  # max over the full cloud
    np.testing.assert_array_equal(out.geodesic, scan.geodesic[keep])
    for j, (old, new) in enumerate(zip(scan.keypoint_index, out.keypoint_index)):
        if keep[old]:
            assert np.array_equal(out.points[new], scan.points[old])
        else:
            assert new == -1
    assert out.normals.shape == (keep.sum(), 3) and out.curvature.shape == (keep.sum(),)


def test_dropout_never_drops_every_camera(scan):
    cfg = {"dropout": {"enabled": True, "keep_prob": 0.0}}
    for seed in range(20):
        p = A.sample_params(np.random.default_rng(seed), cfg, np.unique(scan.camera))
        assert len(p.dropped) == 3  # 4 cameras, exactly one kept
        out, t = A.apply(scan, p, REF)
        assert out.n > 0 and t.shape == (out.n, scan.m)


# ----------------------------------------------------------------------------- calibration
def test_calibration_noise_moves_points_not_labels(scan):
    rng = np.random.default_rng(5)
    cams = np.unique(scan.camera).tolist()
    rot = {c: rng.normal(size=3) * 0.05 for c in cams}
    tr = {c: rng.normal(size=3) * 0.02 for c in cams}
    out, t = A.apply(scan, A.AugmentParams(rotations=rot, translations=tr), REF)
    assert np.array_equal(out.geodesic, scan.geodesic)                  # labels unchanged
    np.testing.assert_array_equal(t, A.compute_targets(scan, REF))
    for c in cams:  # rigid per camera, about its centroid (scipy as the reference)
        sel = scan.camera == c
        p = scan.points[sel].astype(np.float64)
        cen = p.mean(axis=0)
        want = Rotation.from_rotvec(rot[c]).apply(p - cen) + cen + tr[c]
        np.testing.assert_allclose(out.points[sel], want, atol=1e-5)
    # a keypoint moves with its vertex's camera; normals rotate with it
    np.testing.assert_allclose(out.keypoints, out.points[scan.keypoint_index], atol=1e-6)
    c0 = scan.camera[0]
    np.testing.assert_allclose(out.normals[0], Rotation.from_rotvec(rot[c0]).apply(scan.normals[0]),
                               atol=1e-5)


def test_unknown_camera_gets_no_noise(scan):
    out, _ = A.apply(scan, A.AugmentParams(translations={0: np.array([0.1, 0, 0])}), REF)
    moved = scan.camera == 0
    np.testing.assert_allclose(out.points[moved], scan.points[moved] + [0.1, 0, 0], atol=1e-6)
    assert np.array_equal(out.points[~moved], scan.points[~moved])


def test_big_camera_ids_use_binary_search(scan):
    s = scan.replace(camera=scan.camera * 100_000 + 7)
    rot = {int(c): np.array([0.0, 0.0, 0.1]) for c in np.unique(s.camera)}
    a, _ = A.apply(s, A.AugmentParams(rotations=rot), REF)
    b, _ = A.apply(scan, A.AugmentParams(rotations={c: np.array([0, 0, 0.1]) for c in range(4)}), REF)
    np.testing.assert_allclose(a.points, b.points, atol=1e-7)


# ----------------------------------------------------------------------------- everything
def test_all_on_keeps_shapes_and_order(scan):
    rng = np.random.default_rng(0)
    p = A.sample_params(rng, {**ALL, "flip": {"enabled": True, "prob": 1.0},
                              "dropout": {"enabled": True, "keep_prob": 0.7}}, np.unique(scan.camera))
    out, t = A.apply(scan, p, REF)
    assert p.flip and p.dropped and p.has_calibration()
    assert out.n == (~np.isin(scan.camera, p.dropped)).sum()
    assert t.shape == (out.n, scan.m) and t.dtype == np.float32
    assert np.isfinite(t).all() and (t >= 0).all() and (t <= 1).all()
    assert out.points.dtype == np.float32
    lean, t2 = A.apply(scan, p, REF, extras=False)
    np.testing.assert_array_equal(t, t2)
    np.testing.assert_array_equal(out.points, lean.points)
    assert lean.geodesic is None and lean.normals is None and lean.curvature is None


def test_sample_params_seeded_and_paired(scan):
    cams = np.unique(scan.camera)
    a = A.sample_params(np.random.default_rng([1, 2, 3]), ALL, cams)
    b = A.sample_params(np.random.default_rng([1, 2, 3]), ALL, cams)
    assert np.array_equal(a.scale, b.scale) and a.h_side == b.h_side and a.dropped == b.dropped
    assert all(np.array_equal(a.rotations[c], b.rotations[c]) for c in cams.tolist())
    only = A.sample_params(np.random.default_rng([1, 2, 3]), {"scale": {"enabled": True}}, cams)
    assert np.array_equal(only.scale, a.scale)  # ablations share their draws
    assert only.h_side == 0 and not only.flip and not only.rotations and not only.dropped
    assert sorted(a.rotations) == cams.tolist() and a.flip_permutation == CATTLE.flip_permutation


def test_sample_params_distributions():
    rng = np.random.default_rng(0)
    ps = [A.sample_params(rng, ALL, np.arange(17)) for _ in range(2000)]
    scale = np.array([p.scale for p in ps])
    assert abs(scale.mean() - 1) < 0.01 and abs(scale.std() - 0.1) < 0.01
    theta = np.arctan([p.h_side for p in ps])
    assert abs(theta.std() - math.pi / 20) < 0.01
    assert abs(np.mean([p.flip for p in ps]) - 0.5) < 0.05
    rv = np.array([r for p in ps[:200] for r in p.rotations.values()])
    assert abs(rv.std() - 0.03) < 0.003
    drop = np.mean([len(p.dropped) for p in ps]) / 17
    assert abs(drop - 0.05) < 0.01


@pytest.mark.parametrize("bad, match", [
    ({"scale": {"enabled": True, "sigmaa": 0.1}}, "unknown key"),
    ({"rotate": {"enabled": True}}, "unknown part"),
    ({"dropout": {"enabled": True, "keep_prob": 1.5}}, "keep_prob"),
])
def test_bad_config_raises(bad, match):
    with pytest.raises(SemkpError, match=match):
        A.sample_params(np.random.default_rng(0), bad, [0, 1])


def test_no_geodesic_raises(scan):
    with pytest.raises(SemkpError, match="no geodesic"):
        A.apply(scan.replace(geodesic=None), None, REF)


# ----------------------------------------------------------------------------- config group
@pytest.mark.parametrize("name", ["none", "calibration", "dropout", "scale", "flip",
                                  "shear_forward", "shear_sideway", "all"])
def test_aug_configs_share_one_shape(name):
    from hydra import compose, initialize_config_dir
    with initialize_config_dir(config_dir=str(CONF / "aug"), version_base="1.3"):
        cfg = compose(config_name=name)
    from omegaconf import OmegaConf
    cfg = OmegaConf.to_container(cfg)
    extra = A.CLOUD_END + A.OCCLUSION
    assert set(cfg) == set(A.PARTS) | set(extra)
    assert A.check_config(cfg) == {k: {**A.defaults()[k], **cfg[k]} for k in A.PARTS + extra}
    for part, node in cfg.items():
        assert set(node) == set(A.defaults()[part])
        # the paper's parts: on in their own file and in all; the parts not the paper's: off
        assert node["enabled"] == (part in A.PARTS and (name == "all" or name == part))
    # the yaml holds the paper's values
    assert cfg["calibration"]["rotation_sigma"] == 0.03 and cfg["dropout"]["keep_prob"] == 0.95
    assert math.isclose(cfg["shear_forward"]["theta_sigma"], math.pi / 20)
