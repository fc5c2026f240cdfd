"""semkp.augment.cloud_end: strays and a cut below the leg tops, on the box cow of
test_faults (leg tops at z = -0.1, legs down to the floor at z = -1)."""
from __future__ import annotations

import numpy as np
import pytest

from semkp import augment as A
from semkp.augment.cloud_end import augment_cloud_end
from semkp.errors import SemkpError
from tests.test_faults import cow

NONE = A.defaults()


def _cfg(**parts):
    cfg = A.defaults()
    for name, over in parts.items():
        cfg[name] = {**cfg[name], **over}
    return cfg


def _target(scan):
    return np.random.default_rng(5).random((scan.n, 6)).astype(np.float32)


def test_both_off_returns_the_inputs_and_draws_nothing():
    scan = cow()
    target = _target(scan)
    rng = np.random.default_rng(0)
    s, t = augment_cloud_end(scan, target, rng, NONE)
    assert s is scan and t is target
    assert rng.random() == np.random.default_rng(0).random()  # the stream is untouched


def test_strays_append_points_below_the_leg_tops_with_zero_target():
    scan = cow()
    target = _target(scan)
    cfg = _cfg(strays={"enabled": True, "max_share": 0.02})
    s, t = augment_cloud_end(scan, target, np.random.default_rng(1), cfg)
    share = np.random.default_rng(1).uniform(0.0, 0.02)  # the first draw is the share
    added = s.n - scan.n
    assert added == int(round(share * scan.n)) and added > 0
    np.testing.assert_array_equal(s.points[:scan.n], scan.points)
    np.testing.assert_array_equal(t[:scan.n], target)
    assert t.shape == (s.n, 6) and not t[scan.n:].any()
    assert (s.points[scan.n:, 2] < -0.1).all() and (s.points[scan.n:, 2] >= -1.0).all()
    np.testing.assert_array_equal(s.keypoint_index, scan.keypoint_index)


def test_cut_removes_exactly_the_points_below_the_drawn_depth_and_keeps_keypoints():
    scan = cow()
    target = _target(scan)
    cfg = _cfg(cut={"enabled": True, "prob": 1.0, "depth": [0.2, 0.2]})
    s, t = augment_cloud_end(scan, target, np.random.default_rng(2), cfg)
    keep = scan.points[:, 2] >= -0.1 - 0.2
    keep[scan.keypoint_index] = True
    assert s.n == int(keep.sum()) < scan.n
    np.testing.assert_array_equal(s.points, scan.points[keep])
    np.testing.assert_array_equal(t, target[keep])
    np.testing.assert_allclose(s.keypoints, scan.keypoints)
    np.testing.assert_array_equal(s.points[s.keypoint_index], scan.points[scan.keypoint_index])
    # prob 0: never cut, whatever the depth
    none = augment_cloud_end(scan, target, np.random.default_rng(2),
                             _cfg(cut={"enabled": True, "prob": 0.0}))[0]
    assert none.n == scan.n


@pytest.mark.parametrize("part, over, message", [
    ("strays", {"max_share": 0.5}, "aug.strays.max_share"),
    ("cut", {"prob": 2.0}, "aug.cut.prob"),
    ("cut", {"depth": [0.3, 0.1]}, "aug.cut.depth"),
    ("cut", {"depth": 0.1}, "aug.cut.depth"),
])
def test_bad_values_are_refused_with_the_key(part, over, message):
    with pytest.raises(SemkpError, match=message):
        A.check_config(_cfg(**{part: over}))


def test_all_cloud_end_is_all_plus_both_parts():
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf
    from semkp.cli import CONF_DIR
    with initialize_config_dir(config_dir=f"{CONF_DIR}/aug", version_base="1.3"):
        both = OmegaConf.to_container(compose(config_name="all_cloud_end"))
        base = OmegaConf.to_container(compose(config_name="all"))
    assert both["strays"]["enabled"] and both["cut"]["enabled"]
    assert not base["strays"]["enabled"] and not base["cut"]["enabled"]
    assert {k: v for k, v in both.items() if k not in ("strays", "cut")} == \
        {k: v for k, v in base.items() if k not in ("strays", "cut")}


def test_in_the_data_pipeline_the_parts_draw_from_their_own_stream(tmp_path):
    # on but neutral (prob 0, share 0): every item is the one of the paper's augmentations
    # alone, bit for bit; on for real: the items change and still have train_points points
    from semkp import data as D
    from tests.test_data import REF, write_cohort
    files = write_cohort(tmp_path, 2)
    paper = {**A.defaults(), **{p: {**A.defaults()[p], "enabled": True} for p in A.PARTS}}
    neutral = {**paper, "strays": {"enabled": True, "max_share": 0.0},
               "cut": {"enabled": True, "prob": 0.0, "depth": [0.0, 0.3]}}
    real = {**paper, "strays": {"enabled": True, "max_share": 0.05},
            "cut": {"enabled": True, "prob": 1.0, "depth": [0.0, 0.3]}}
    make = lambda aug: D.ScanDataset(files, train=True, aug=aug, target=REF, train_points=64, seed=3)
    for i in range(2):
        a, b, c = make(paper)[(0, i)], make(neutral)[(0, i)], make(real)[(0, i)]
        for key in ("points", "target", "camera", "keypoint_index"):
            np.testing.assert_array_equal(a[key], b[key])
        assert c["points"].shape == a["points"].shape == (64, 3)
        assert not np.array_equal(a["points"], c["points"])
