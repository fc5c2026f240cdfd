"""The neck bends at its base (generator v5, animal.neck_base_arc): the neck keypoint
stays at the base of the neck whatever the head does, as docs/RIG.md's annotation rule
says; with neck_base_arc 0 (the v4 presets) the neck and its keypoint are as before."""
from __future__ import annotations

import numpy as np
import pytest

from semkp.errors import SemkpError
from semkp.scan import CATTLE
from semkp.synthetic import load_preset, parse_config
from semkp.synthetic.body import build_body, neck_base
from semkp.synthetic.params import sample_animal

NECK = CATTLE.names.index("neck")
FORE = [CATTLE.names.index("right_front_leg"), CATTLE.names.index("left_front_leg")]


@pytest.fixture(scope="module")
def animal():
    g = load_preset("default")
    p = sample_animal(np.random.default_rng(3), g.animal, g.posture)
    return p.replace(leg_swing=(0.0,) * 4, neck_yaw=0.0, yaw=0.0)


def keypoints(p, pitch):
    return build_body(p.replace(neck_pitch=float(pitch))).keypoints


def test_neck_keypoint_stays_at_the_base_at_every_pitch(animal):
    assert animal.neck_base_arc == pytest.approx(0.24)
    kps = [keypoints(animal, pitch) for pitch in (-40, -20, 0, 20, 40)]
    necks = np.stack([k[NECK] for k in kps])
    # the same point of the trunk (to the mesh's facets: the ray lands on a chord)
    assert np.ptp(necks, axis=0).max() < 0.005
    np.testing.assert_allclose(necks[2], neck_base(animal), atol=0.01)
    ahead = kps[2][FORE, 1].mean() - necks[2, 1]
    assert 0.20 < ahead < 0.26   # docs/RIG.md: 24 cm ahead of the fore-leg tops on the real scan
    # only the neck keypoint depends on the head
    np.testing.assert_allclose(np.delete(kps[0], NECK, 0), np.delete(kps[4], NECK, 0), atol=1e-9)


def test_a_raised_head_rises_ahead_of_the_base_not_over_the_fore_legs(animal):
    from semkp.synthetic.body import body_mesh, first_hits
    ys = np.array([-0.10, -0.40])       # over the withers' front; 40 cm ahead of the fore legs
    top = lambda p: first_hits(body_mesh(p), np.stack([np.zeros(2), ys, np.full(2, 3.0)], 1),
                               np.tile([0.0, 0.0, -1.0], (2, 1)))[:, 2]
    base = top(animal.replace(neck_pitch=40.0))
    old = top(animal.replace(neck_pitch=40.0, neck_base_arc=0.0))
    w0 = animal.withers_height - animal.hump_height
    assert base[0] < w0 + 0.01          # the withers' front stays the withers
    assert old[0] > w0 + 0.15           # v4: the raised neck stood over it
    assert base[1] > w0 + 0.25          # the raised neck 40 cm ahead


def test_v4_neck_rides_with_the_head(animal):
    old = animal.replace(neck_base_arc=0.0)
    lo, hi = keypoints(old, -40)[NECK], keypoints(old, 40)[NECK]
    assert hi[1] - lo[1] > 0.4          # 48 cm along the body over the pitch range


def test_config_keeps_old_digests_and_checks_the_range():
    g = load_preset("default")
    d = g.to_dict()
    assert g.version == 5 and d["animal"]["neck_base_arc"] == 0.24
    v4 = load_preset("v4_neck40").to_dict()
    assert "neck_base_arc" not in v4["animal"] and v4["version"] == 4  # left out at 0
    # the data sets of the v4 records keep their cache folders
    assert load_preset("v4_neck40").digest() == "270d16d5d260ffea"   # the bundled model's of 2026-12-21
    assert load_preset("v4").digest() == "71a84766e17cedb6"
    with pytest.raises(SemkpError, match="neck_base_arc must be in"):
        parse_config({**d, "animal": {**d["animal"], "neck_base_arc": 0.6}})
