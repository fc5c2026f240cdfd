"""semkp.robustness.faults on hand-made scans with known camera ids: exact answers."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from semkp.cameras import CameraLayout
from semkp.errors import SemkpError
from semkp.robustness.faults import (FAULTS, Fault, FaultSettings, add_strays, affected_by, apply_fault,
                          cut_below, drop_cameras, fault_list, fault_rng, keypoint_cameras,
                          leg_indices, move_cameras, neighbourhood_counts, read_residual,
                          recalibration, registration_error, settings_from_config)
from semkp.scan import CATTLE, KeypointSchema, Scan

FAULT_CFG = {
    "drop_random": {"cameras": [1, 2, 4]}, "drop_keypoint": {"cameras": [1, 2]},
    "kick": {"severities": [[0.5, 0.5], [1, 1], [2, 2], [4, 4]]},
    "row": {"rows": ["right_lower", "right_upper", "left_lower", "left_upper"]},
    "recalibrated": {"scales": [1.0], "residual": None}, "strays": {"fractions": [0.002, 0.004, 0.01]},
    "cut": {"depths": [0.0, 0.025, 0.05, 0.10]}, "affected": {"radius": 0.10, "share": 0.25},
}
LAYOUT = CameraLayout.default()


def cow(cameras=(0, 1, 5, 6, 9, 10, 13), seed=0, n_body=3000, n_leg=250) -> Scan:
    """A box body (x -0.3..0.3, y -0.8..0.8, z -0.1..0.1) on four leg columns down to the
    floor at z = -1. Camera ids by place: the right side (x < 0) of the body to cameras[0],
    cameras[1]; the left to cameras[2], cameras[3]; the top face to cameras[4]; the legs:
    right legs cameras[5], left legs cameras[6]. Keypoints are vertices: the four leg tops
    (z = -0.1), the hip and the neck on top."""
    rng = np.random.default_rng(seed)
    body = rng.uniform([-0.3, -0.8, -0.1], [0.3, 0.8, 0.1], (n_body, 3))
    c = np.asarray(cameras)
    right, upper = body[:, 0] < 0, body[:, 2] > 0
    cam = np.where(right, np.where(upper, c[1], c[0]), np.where(upper, c[3], c[2]))
    cam = np.where(body[:, 2] > 0.09, c[4], cam)
    legs, leg_cam = [], []
    tops = {"right_rear_leg": (-0.2, 0.6), "right_front_leg": (-0.2, -0.6),
            "left_front_leg": (0.2, -0.6), "left_rear_leg": (0.2, 0.6)}
    for name, (x, y) in tops.items():
        z = np.concatenate([[-0.1], rng.uniform(-1.0, -0.1, n_leg - 1)])
        legs.append(np.stack([x + 0.03 * rng.normal(size=n_leg) * (z < -0.1), np.full(n_leg, y)
                              + 0.03 * rng.normal(size=n_leg) * (z < -0.1), z], 1))
        leg_cam.append(np.full(n_leg, c[5] if x < 0 else c[6]))
    points = np.concatenate([body, *legs]).astype(np.float32)
    camera = np.concatenate([cam, *leg_cam])
    top = np.flatnonzero(camera == c[4])
    hip = top[np.argmin(np.abs(points[top, 1] - 0.7) + np.abs(points[top, 0]))]
    neck = top[np.argmin(np.abs(points[top, 1] + 0.7) + np.abs(points[top, 0]))]
    leg_top = {name: n_body + i * n_leg for i, name in enumerate(tops)}
    index = [leg_top["right_rear_leg"], leg_top["right_front_leg"], hip, neck,
             leg_top["left_front_leg"], leg_top["left_rear_leg"]]
    return Scan(points=points, keypoint_index=np.array(index), keypoints=points[index],
                camera=camera, name=f"cow{seed}")


# ----------------------------------------------------------------------------- dropout
def test_drop_random_removes_exactly_the_drawn_cameras_and_seeds_repeat():
    scan = cow()
    settings = FaultSettings(layout=LAYOUT)
    faults = [f for f in fault_list(FAULT_CFG, "drop_random")]
    assert [f.value for f in faults] == [1, 2, 4]
    sets = []
    for f in faults:
        (out,) = apply_fault(scan, f, fault_rng(0, f, scan.name), settings)
        ids = [int(i) for i in out.detail.split()[1:]]
        assert len(ids) == f.value and set(ids) <= set(np.unique(scan.camera))
        keep = ~np.isin(scan.camera, ids)
        np.testing.assert_array_equal(out.scan.points, scan.points[keep])  # others all kept, in order
        assert not np.isin(out.scan.camera, ids).any()
        np.testing.assert_array_equal(out.scan.keypoints, scan.keypoints)  # scored against these
        again = apply_fault(scan, f, fault_rng(0, f, scan.name), settings)[0]
        np.testing.assert_array_equal(again.scan.points, out.scan.points)
        sets.append(set(ids))
    assert sets[0] <= sets[1] <= sets[2]  # severities share their draw: nested
    other = [apply_fault(scan, faults[1], fault_rng(s, faults[1], scan.name), settings)[0].detail
             for s in range(1, 6)]
    assert len(set(other)) > 1  # another seed, other cameras


def test_drop_random_skips_a_scan_with_too_few_cameras():
    scan = cow(cameras=(0, 0, 1, 1, 1, 0, 1))  # two cameras in all
    settings = FaultSettings()
    f = Fault("drop_random", "2 cameras", 2, 1)
    assert apply_fault(scan, f, fault_rng(0, f, scan.name), settings) == []
    assert settings.notes[("drop_random", "2 cameras")] == {"skipped: the scan has only 2 camera(s)": 1}


def test_drop_keypoint_picks_the_cameras_a_hand_count_picks():
    # keypoint 0 at the origin; within 10 cm: camera 3 x5, camera 7 x4, camera 1 x2,
    # camera 8 x4 (ties with 7: the lower id wins); camera 0 x50 at 20 cm (outside)
    pts, cams = [], []
    for cam, k, r in ((3, 5, 0.05), (7, 4, 0.06), (1, 2, 0.09), (8, 4, 0.07), (0, 50, 0.2)):
        ang = np.linspace(0, 2 * np.pi, k, endpoint=False)
        pts.append(np.stack([r * np.cos(ang), r * np.sin(ang), np.zeros(k)], 1))
        cams.append(np.full(k, cam))
    far = np.array([[5.0, 0, 0]] * 5)  # the other keypoints, far away, seen by camera 9
    pts, cams = np.concatenate([*pts, far]), np.concatenate([*cams, np.full(5, 9)])
    kp = np.concatenate([[[0.0, 0, 0]], far])
    scan = Scan(points=pts, keypoint_index=np.full(6, -1), keypoints=kp, camera=cams)
    assert keypoint_cameras(scan, 0, 1) == [3]
    assert keypoint_cameras(scan, 0, 2) == [3, 7]
    assert keypoint_cameras(scan, 0, 3) == [3, 7, 8]
    f = Fault("drop_keypoint", "2 cameras", 2, 1)
    out = apply_fault(scan, f, fault_rng(0, f, "x"), FaultSettings())
    assert len(out) == 6  # one input per keypoint
    assert out[0].detail == "right_rear_leg: cameras 3 7"
    np.testing.assert_array_equal(out[0].affected, [1, 0, 0, 0, 0, 0])
    assert not np.isin(out[0].scan.camera, [3, 7]).any() and (out[0].scan.camera == 8).sum() == 4


def test_affected_by_is_the_share_of_the_neighbourhood():
    scan = cow()
    # the right legs' camera holds the whole 10 cm ball of each right leg top but for the
    # body points nearby; the left legs' camera none of it
    # the right legs' camera (10) holds the leg part of each right leg top's 10 cm ball
    # (about half of it: the rest is body), none of the left ones' or the top's
    ids, counts = neighbourhood_counts(scan)
    share = counts[:, list(ids).index(10)] / counts.sum(1)
    assert (share[[0, 1]] > 0.25).all() and (share[[0, 1]] < 1).all() and (share[2:] == 0).all()
    aff = affected_by(scan, [10], share=0.25)
    np.testing.assert_array_equal(aff, [True, True, False, False, False, False])
    np.testing.assert_array_equal(affected_by(scan, [10], share=share[[0, 1]].max() + 1e-9),
                                  [False] * 6)


# ----------------------------------------------------------------------------- kick
def test_move_cameras_is_the_rigid_motion_about_the_cameras_centroid():
    scan = cow()
    rv, t = np.array([0.01, -0.02, 0.03]), np.array([0.004, 0.0, -0.002])
    out = move_cameras(scan, {5: rv}, {5: t})
    mine = scan.camera == 5
    c = scan.points[mine].astype(np.float64).mean(0)
    want = Rotation.from_rotvec(rv).apply(scan.points[mine] - c) + c + t
    np.testing.assert_allclose(out.points[mine], want, atol=2e-6)
    np.testing.assert_array_equal(out.points[~mine], scan.points[~mine])
    np.testing.assert_array_equal(out.keypoints, scan.keypoints)


@pytest.mark.parametrize("level", range(4))
def test_kick_moves_one_camera_by_the_stated_angle_and_shift_and_no_other(level):
    scan = cow()
    f = fault_list(FAULT_CFG, ["kick"])[level]
    deg, cm = f.value
    (out,) = apply_fault(scan, f, fault_rng(3, f, scan.name), FaultSettings())
    cam = int(out.detail.split()[1])
    moved = np.flatnonzero(np.any(out.scan.points != scan.points, axis=1))
    assert set(np.unique(scan.camera[moved])) == {cam}  # only that camera's points move
    mine = scan.camera == cam
    p, q = scan.points[mine].astype(np.float64), out.scan.points[mine].astype(np.float64)
    c = p.mean(0)
    # the rigid motion that maps them (Kabsch): its angle and the centroid's shift
    rot, _ = Rotation.align_vectors(q - q.mean(0), p - c)
    assert math.isclose(np.degrees(rot.magnitude()), deg, abs_tol=1e-3)
    assert math.isclose(np.linalg.norm(q.mean(0) - c) * 100, cm, abs_tol=1e-4)
    np.testing.assert_allclose(rot.apply(p - c) + q.mean(0), q, atol=5e-6)
    # the same camera, axis and direction at every severity (paired curves)
    first = apply_fault(scan, fault_list(FAULT_CFG, ["kick"])[0], fault_rng(3, f, scan.name))[0]
    assert first.detail == out.detail


# ----------------------------------------------------------------------------- row
def test_row_drops_the_rows_cameras_and_notes_the_absent_ones():
    scan = cow(cameras=(0, 4, 5, 13, 9, 10, 7))  # right_upper = 0 1 2 10: 1, 2 absent
    st = FaultSettings(layout=LAYOUT)
    faults = {f.value: f for f in fault_list(FAULT_CFG, "row")}
    (out,) = apply_fault(scan, faults["right_upper"], fault_rng(0, faults["right_upper"], "x"), st)
    assert out.detail == "cameras 0 10"
    assert not np.isin(out.scan.camera, [0, 10]).any()
    assert out.scan.n == scan.n - np.isin(scan.camera, [0, 10]).sum()
    assert st.notes[("row", "right_upper")] == {"cameras 1 2 absent": 1}
    # right_lower = 3 4 11 12: only 4 is there
    (low,) = apply_fault(scan, faults["right_lower"], fault_rng(0, faults["right_lower"], "x"), st)
    assert low.detail == "cameras 4"
    none = cow(cameras=(5, 6, 7, 8, 9, 13, 14))  # no right camera at all
    assert apply_fault(none, faults["right_upper"], fault_rng(0, faults["right_upper"], "x"), st) == []
    assert "skipped: none of cameras 0 1 2 10 in the scan" in st.notes[("row", "right_upper")]


def test_row_needs_a_layout_and_a_known_row():
    scan = cow()
    with pytest.raises(SemkpError, match="fault row needs a camera layout"):
        apply_fault(scan, Fault("row", "x", "right_upper"), np.random.default_rng(0))
    with pytest.raises(SemkpError, match="unknown row 'middle'"):
        apply_fault(scan, Fault("row", "middle", "middle"), np.random.default_rng(0),
                    FaultSettings(layout=LAYOUT))


# ----------------------------------------------------------------------------- recalibrated
def test_recalibrated_moves_every_camera_rigidly_with_the_configured_sigmas():
    scan = cow()
    f = fault_list(FAULT_CFG, "recalibrated")[0]
    st = settings_from_config(FAULT_CFG)
    (out,) = apply_fault(scan, f, fault_rng(0, f, scan.name), st)
    assert out.affected.all()
    for cam in np.unique(scan.camera):  # each camera: moved, and rigidly
        mine = np.flatnonzero(scan.camera == cam)[:50]
        assert np.abs(out.scan.points[mine] - scan.points[mine]).max() > 0
        d0 = np.linalg.norm(scan.points[mine, None] - scan.points[None, mine], axis=-1)
        d1 = np.linalg.norm(out.scan.points[mine, None] - out.scan.points[None, mine], axis=-1)
        np.testing.assert_allclose(d1, d0, atol=2e-6)
    rot, tr = recalibration(np.random.default_rng(1), np.arange(4000), 0.0042, 0.00125)
    assert math.isclose(np.std(np.stack(list(rot.values()))), 0.0042, rel_tol=0.03)
    assert math.isclose(np.std(np.stack(list(tr.values()))), 0.00125, rel_tol=0.03)


def test_registration_error_by_hand():
    # two cameras side by side, 5 mm apart at the seam; camera 1 shifted by 3 mm in x
    a = np.stack([np.linspace(-0.1, 0, 21), np.zeros(21), np.zeros(21)], 1)
    b = a + [0.105, 0, 0]
    scan = Scan(points=np.concatenate([a, b]), keypoint_index=[0], keypoints=a[:1],
                camera=np.r_[np.zeros(21), np.ones(21)])
    moved = move_cameras(scan, {}, {1: np.array([0.003, 0, 0])})
    err = registration_error(scan, moved, max_gap=0.006)
    np.testing.assert_allclose(err, [0.003, 0.003], atol=1e-7)  # the two seam points only


def test_a_measured_residual_is_applied_as_given(tmp_path):
    scan = cow()
    res = {"cameras": {"5": {"rotation": [0, 0, 0.01], "translation": [0.001, 0, 0]}}}
    (tmp_path / "r.json").write_text(json.dumps(res))
    st = settings_from_config({**FAULT_CFG, "recalibrated": {"residual": str(tmp_path / "r.json")}})
    f = fault_list({**FAULT_CFG, "recalibrated": {"residual": "x"}}, "recalibrated")[0]
    assert f.severity == "measured residual"
    (out,) = apply_fault(scan, f, fault_rng(0, f, scan.name), st)
    want = move_cameras(scan, {5: np.array([0, 0, 0.01])}, {5: np.array([0.001, 0, 0])})
    np.testing.assert_array_equal(out.scan.points, want.points)
    (tmp_path / "bad.json").write_text('{"cameras": {"5": {"rotation": [0, 0]}}}')
    with pytest.raises(SemkpError, match=r"bad\.json: calibration residual: expected JSON"):
        read_residual(tmp_path / "bad.json")
    with pytest.raises(SemkpError, match="calibration residual file not found"):
        read_residual(tmp_path / "none.json")


# ----------------------------------------------------------------------------- strays, cut
@pytest.mark.parametrize("fraction", [0.002, 0.004, 0.01])
def test_strays_count_place_cameras_and_seeding(fraction):
    scan = cow()
    side = LAYOUT.side_cameras
    out = add_strays(scan, fraction, np.random.default_rng(4), CATTLE, side)
    n_add = round(fraction * scan.n)
    assert out.n == scan.n + n_add
    np.testing.assert_array_equal(out.points[:scan.n], scan.points)  # appended
    np.testing.assert_array_equal(out.keypoint_index, scan.keypoint_index)
    new, new_cam = out.points[scan.n:], out.camera[scan.n:]
    z_leg = scan.keypoints[leg_indices(CATTLE), 2].mean()
    assert (new[:, 2] < z_leg).all()                       # below the leg tops
    assert (new[:, 2] >= scan.points[:, 2].min()).all()    # not under the floor
    assert np.isin(new_cam, side).all() and np.isin(new_cam, np.unique(scan.camera)).all()
    again = add_strays(scan, fraction, np.random.default_rng(4), CATTLE, side)
    np.testing.assert_array_equal(again.points, out.points)
    other = add_strays(scan, fraction, np.random.default_rng(5), CATTLE, side)
    assert not np.array_equal(other.points, out.points)


def test_strays_lie_off_the_surface_beside_the_legs():
    from scipy.spatial import cKDTree
    scan = cow()
    out = add_strays(scan, 0.1, np.random.default_rng(4), CATTLE, LAYOUT.side_cameras)
    new = out.points[scan.n:]
    legs_xy = scan.keypoints[leg_indices(CATTLE), :2]
    off = np.linalg.norm(new[:, None, :2] - legs_xy[None], axis=-1).min(1)
    assert np.median(off) > 0.10            # beside the leg columns (3 cm wide), not on them
    gap, _ = cKDTree(scan.points).query(new)
    assert np.median(gap) > 0.05            # in the air, not on the surface


def test_strays_fraction_zero_and_bad_fraction():
    scan = cow()
    assert add_strays(scan, 0.0, np.random.default_rng(0)) is scan
    with pytest.raises(SemkpError, match="strays: fraction 1.5 must be in"):
        add_strays(scan, 1.5, np.random.default_rng(0))


@pytest.mark.parametrize("depth", [0.0, 0.025, 0.05, 0.10])
def test_cut_removes_every_point_below_the_leg_tops_minus_depth_but_the_keypoints(depth):
    scan = cow()
    f = Fault("cut", f"{depth}", depth)
    (out,) = apply_fault(scan, f, np.random.default_rng(0))
    z_cut = scan.keypoints[leg_indices(CATTLE), 2].mean() - depth
    keep = scan.points[:, 2] >= z_cut
    keep[scan.keypoint_index] = True
    np.testing.assert_array_equal(out.scan.points, scan.points[keep])
    np.testing.assert_array_equal(cut_below(scan, depth).points, out.scan.points)
    np.testing.assert_array_equal(out.scan.points[out.scan.keypoint_index], scan.keypoints)
    np.testing.assert_array_equal(out.affected, [1, 1, 0, 0, 1, 1])
    assert out.detail == f"{int((~keep).sum())} points removed"


# ----------------------------------------------------------------------------- config
def test_fault_list_expands_every_severity_and_refuses_bad_ones():
    faults = fault_list(FAULT_CFG)
    assert [f.name for f in faults] == ["drop_random"] * 3 + ["drop_keypoint"] * 2 + ["kick"] * 4 \
        + ["row"] * 4 + ["recalibrated"] + ["strays"] * 3 + ["cut"] * 4
    assert [f.severity for f in faults if f.name == "kick"] == [
        "0.5 deg, 0.5 cm", "1 deg, 1 cm", "2 deg, 2 cm", "4 deg, 4 cm"]
    assert [f.name for f in fault_list(FAULT_CFG, "kick,cut")] == ["kick"] * 4 + ["cut"] * 4
    with pytest.raises(SemkpError, match="faults: unknown fault 'bump'"):
        fault_list(FAULT_CFG, ["kick", "bump"])
    with pytest.raises(SemkpError, match=r"fault.kick.severities: \[1\] is not a \[degrees, cm\] pair"):
        fault_list({**FAULT_CFG, "kick": {"severities": [[1]]}}, "kick")
    with pytest.raises(SemkpError, match="fault.strays.fractions: fraction 2 must be"):
        fault_list({**FAULT_CFG, "strays": {"fractions": [2]}}, "strays")
    assert set(FAULTS) == {f.name for f in faults}


def test_a_schema_without_legs_is_refused_by_strays_and_cut():
    schema = KeypointSchema(names=("a", "b"), flip_permutation=(0, 1))
    with pytest.raises(SemkpError, match="has no leg keypoint"):
        leg_indices(schema)


def test_drop_cameras_of_an_empty_list_is_the_scan():
    scan = cow()
    assert drop_cameras(scan, []) is scan
