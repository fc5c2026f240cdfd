"""Generator v4's draws (issue 26): the herd drawn across docs/RIG.md's ranges and a
little past them, the hip keypoint's annotation rule, raised heads, the crop ends drawn
per scan, and the camera rows of the real rig."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from semkp.cameras import CameraLayout
from semkp.errors import SemkpError
from semkp.scan import CATTLE
from semkp.synthetic import draw_collection, load_preset, parse_config
from semkp.synthetic.body import build_body
from semkp.synthetic.collection import scan_rig
from semkp.synthetic.generate import draw_animal
from semkp.synthetic.params import _clipped_normal, sample_animal


@pytest.fixture(scope="module")
def g():
    return load_preset("default")


def test_clipped_normal_by_hand():
    rng = np.random.default_rng(0)  # unused by the formula; the z is given
    spec = (1.0, 0.8, 1.2)          # range 0.4
    assert _clipped_normal(rng, spec, 1.0, 0.35, 0.1) == pytest.approx(1.14)
    assert _clipped_normal(rng, spec, 3.0, 0.35, 0.1) == pytest.approx(1.24)   # 1.2 + 0.1 * 0.4
    assert _clipped_normal(rng, spec, -3.0, 0.35, 0.1) == pytest.approx(0.76)
    assert _clipped_normal(rng, spec, 3.0, 0.25, 0.0) == pytest.approx(1.2)     # v3's rule


def test_default_herd_fills_the_rig_ranges(g):
    rng = np.random.default_rng(1)
    animals = [sample_animal(rng, g.animal, g.posture) for _ in range(400)]
    for name in ("hip_height", "body_length", "rib_width", "chest_depth"):
        mean, lo, hi = getattr(g.animal, name)
        v = np.array([getattr(a, name) for a in animals])
        # both ends of docs/RIG.md's range are reached, and a few animals lie past them
        assert v.min() < lo + 0.02 * (hi - lo) and v.max() > hi - 0.02 * (hi - lo), name
        assert 0.02 < np.mean((v < lo) | (v > hi)) < 0.3, name
        margin = g.animal.clip_margin * (hi - lo)
        assert v.min() >= lo - margin - 1e-12 and v.max() <= hi + margin + 1e-12, name
    pitch = np.array([a.neck_pitch for a in animals])
    assert pitch.min() < -38 and pitch.max() > 38   # raised and lowered heads: -40..+40 degrees
    assert all(a.belly_sag >= 0 for a in animals)


def test_a_walk_couples_the_legs_swings_and_costs_no_draw_without_it(g):
    """posture.gait_coupling 1: the four swings of one walk (lateral sequence), so each
    pair (fore, hind) swings in antiphase and within the range; 0 (the default): the
    legs drawn on their own from the same random stream as before the option existed."""
    import dataclasses
    walk = dataclasses.replace(g.posture, gait_coupling=1.0)
    for seed in range(20):
        a = np.array(sample_animal(np.random.default_rng(seed), g.animal, walk).leg_swing)
        # LEGS = right_rear, right_front, left_front, left_rear
        assert a[1] == pytest.approx(-a[2], abs=1e-9) and a[0] == pytest.approx(-a[3], abs=1e-9)
        assert np.abs(a).max() <= g.posture.leg_swing + 1e-9
        # a quarter stride between hind and fore of one side: sin^2 + cos^2
        assert a[3] ** 2 + a[2] ** 2 == pytest.approx(g.posture.leg_swing ** 2)
    # the default leaves it out of the digest (its cache folder stays) and draws the
    # swings as independent uniforms, the first draws of the posture
    from semkp.synthetic.config import parse_config
    d = g.to_dict()
    assert "gait_coupling" not in d["posture"] and g.posture.gait_coupling == 0.0
    assert parse_config({**d, "posture": {**d["posture"], "gait_coupling": 0.0}}).digest() == g.digest()
    assert parse_config({**d, "posture": {**d["posture"], "gait_coupling": 1.0}}).digest() != g.digest()
    rng = np.random.default_rng(5)
    a = sample_animal(rng, g.animal, g.posture)
    b = sample_animal(np.random.default_rng(5), g.animal, walk)
    assert a.leg_swing != b.leg_swing and a.hip_height == b.hip_height  # the herd's draws before it
    with pytest.raises(SemkpError, match="gait_coupling must be in"):
        parse_config({**d, "posture": {**d["posture"], "gait_coupling": 1.5}})


def test_the_walk_v5_preset_is_the_default_with_the_legs_of_one_walk(g):
    """conf/synthetic/walk_v5.yaml: today's default, posture.gait_coupling 1 and nothing
    else changed (the thirty-seventh test's herd)."""
    w = load_preset("walk_v5")
    assert w.posture.gait_coupling == 1.0
    d, e = g.to_dict(), w.to_dict()
    assert e["posture"].pop("gait_coupling") == 1.0
    assert e == d and w.digest() != g.digest()


def test_hip_keypoint_rule_moves_only_the_hip(g):
    p, _ = draw_animal(g, draw_collection(g, "pytest"), 0)
    a = build_body(p.replace(hip_keypoint_behind=0.10)).keypoints
    b = build_body(p.replace(hip_keypoint_behind=0.15)).keypoints
    hip = CATTLE.names.index("hip")
    # the hip's ray comes down from above at y = yh + hip_keypoint_behind (animal frame)
    assert b[hip, 1] - a[hip, 1] == pytest.approx(0.05, abs=1e-9)
    others = [i for i in range(CATTLE.m) if i != hip]
    np.testing.assert_array_equal(a[others], b[others])


def test_crop_ends_drawn_per_scan(g):
    coll = draw_collection(g, "pytest")
    assert g.collection.scan_box_y > 0
    ends = np.array([scan_rig(g, coll, i).box_y for i in range(200)])
    assert scan_rig(g, coll, 3).box_y == scan_rig(g, coll, 3).box_y      # seeded by the index
    dev = ends - np.array(coll.rig.box_y)
    assert 0.8 * g.collection.scan_box_y < dev.std(axis=0).min() < 1.2 * g.collection.scan_box_y
    assert abs(np.corrcoef(dev.T)[0, 1]) < 0.2                           # the two ends apart
    # the rest of the rig is the collection's, and the animal's draws do not move
    assert dataclasses.replace(scan_rig(g, coll, 5), box_y=coll.rig.box_y) == coll.rig
    still = parse_config({**g.to_dict(), "collection": {**g.to_dict()["collection"], "scan_box_y": 0.0}})
    assert scan_rig(still, coll, 5) is coll.rig
    assert draw_animal(g, coll, 5)[0] == draw_animal(still, draw_collection(still, "pytest"), 5)[0]


def test_camera_rows_are_the_real_rigs():
    # docs/RIG.md: rows by the median height of each camera's points on a real scan
    rows = CameraLayout.default().rows
    assert set(rows["right_lower"]) == {3, 4, 11, 12} and set(rows["left_lower"]) == {7, 8, 15, 16}
    assert set(rows["right_upper"]) == {0, 1, 2, 10} and set(rows["left_upper"]) == {5, 6, 13, 14}
    assert tuple(rows["top"]) == (9,)
