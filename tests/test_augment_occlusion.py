"""semkp.augment.occlusion: a keypoint's main cameras dropped, on the box cow of
test_faults (right side cameras 0 and 1, left 5 and 6, top 9, right legs 10, left legs 13)."""
from __future__ import annotations

import numpy as np
import pytest

from semkp import augment as A
from semkp.augment.occlusion import augment_occlusion, draw_occlusion, main_cameras
from semkp.errors import SemkpError
from tests.test_faults import cow


def _cfg(**over):
    cfg = A.defaults()
    cfg["occlusion"] = {**cfg["occlusion"], "enabled": True, **over}
    return cfg


def _target(scan):
    return np.random.default_rng(5).random((scan.n, 6)).astype(np.float32)


def test_main_cameras_rank_by_a_hand_count_with_ties_to_the_lower_id():
    points = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.02, 0], [0.03, 0, 0], [0, 0, 0.04],
                       [0.5, 0, 0]], np.float32)
    camera = np.array([7, 7, 3, 3, 9, 2])  # within 5 cm: 7 x2, 3 x2, 9 x1; camera 2 far
    assert main_cameras(points, camera, np.zeros(3), 2, 0.05) == [3, 7]  # tie: lower id first
    assert main_cameras(points, camera, np.zeros(3), 5, 0.05) == [3, 7, 9]  # none with 0 points
    assert main_cameras(points, camera, np.zeros(3), 1, 0.035) == [3]
    assert main_cameras(points, camera, np.full(3, 9.0), 2, 0.05) == []


def test_the_fault_and_the_augmentation_rank_cameras_alike():
    from semkp.robustness.faults import keypoint_cameras
    scan = cow()
    for j in range(scan.m):
        assert keypoint_cameras(scan, j, 2, 0.1) == main_cameras(
            scan.points, scan.camera, scan.keypoints[j], 2, 0.1)


def test_off_returns_the_inputs_and_draws_nothing():
    scan, rng = cow(), np.random.default_rng(0)
    target = _target(scan)
    s, t = augment_occlusion(scan, target, rng, A.defaults())
    assert s is scan and t is target
    assert rng.random() == np.random.default_rng(0).random()


def test_on_it_drops_exactly_the_drawn_keypoints_main_cameras():
    scan = cow()
    target = _target(scan)
    cfg = _cfg(prob=1.0, cameras=[2])
    for seed in range(6):
        s, t = augment_occlusion(scan, target, np.random.default_rng(seed), cfg)
        rng = np.random.default_rng(seed)
        rng.random()                       # the coin
        j = int(rng.integers(scan.m))      # the keypoint
        ids = main_cameras(scan.points, scan.camera, scan.keypoints[j], 2, 0.10)
        keep = ~np.isin(scan.camera, ids)
        assert len(ids) == 2 and s.n == int(keep.sum()) < scan.n
        np.testing.assert_array_equal(s.points, scan.points[keep])
        np.testing.assert_array_equal(t, target[keep])  # kept points keep their targets
        assert not np.isin(s.camera, ids).any()
        assert s.keypoint_index[j] == -1  # its vertex went with its camera
        np.testing.assert_array_equal(s.keypoints, scan.keypoints)  # coordinates stay


def test_the_right_rear_leg_loses_its_leg_camera_and_its_side():
    # the leg top at (-0.2, 0.6, -0.1): within 10 cm the right-leg camera 10 and the right
    # side's lower camera 0 hold the points (the top face, camera 9, is 20 cm above)
    scan = cow()
    ids = main_cameras(scan.points, scan.camera, scan.keypoints[0], 2, 0.10)
    assert set(ids) == {0, 10}


def test_prob_zero_never_and_prob_one_always_and_about_prob_in_between():
    scan = cow()
    never = [draw_occlusion(scan, np.random.default_rng(s), _cfg(prob=0.0)["occlusion"])
             for s in range(50)]
    always = [draw_occlusion(scan, np.random.default_rng(s), _cfg(prob=1.0)["occlusion"])
              for s in range(50)]
    assert all(d is None for d in never) and all(d is not None for d in always)
    some = [draw_occlusion(scan, np.random.default_rng(s), _cfg(prob=0.25)["occlusion"])
            for s in range(400)]
    share = np.mean([d is not None for d in some])
    assert 0.18 < share < 0.32  # 0.25 +- 3.3 sigma of 400 draws
    ks = {len(d[1]) for d in always}
    assert ks == {1, 2}  # k uniform from [1, 2]


def test_it_never_drops_every_camera():
    scan = cow()
    one = scan.select(np.flatnonzero(scan.camera == 10))  # the right legs' camera alone
    assert draw_occlusion(one, np.random.default_rng(0), _cfg(prob=1.0)["occlusion"]) is None


@pytest.mark.parametrize("over, message", [
    ({"prob": 1.5}, r"aug.occlusion.prob = 1.5: expected a number in \[0, 1\]"),
    ({"radius": 0.0}, r"aug.occlusion.radius = 0.0: expected a number in"),
    ({"cameras": []}, r"aug.occlusion.cameras = \[\]: expected a non-empty list"),
    ({"cameras": [0, 2]}, r"aug.occlusion.cameras = \[0, 2\]: expected a non-empty list"),
    ({"cameras": 2}, r"aug.occlusion.cameras = 2: expected a non-empty list"),
    ({"k": 2}, r"aug.occlusion: unknown key\(s\) \['k'\]"),
])
def test_bad_settings_are_refused_in_one_line(over, message):
    with pytest.raises(SemkpError, match=message):
        A.check_config(_cfg(**over))


def test_all_occlusion_is_all_plus_the_part():
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf
    from semkp.cli import CONF_DIR
    with initialize_config_dir(config_dir=f"{CONF_DIR}/aug", version_base="1.3"):
        occ = OmegaConf.to_container(compose(config_name="all_occlusion"))
        base = OmegaConf.to_container(compose(config_name="all"))
    assert occ["occlusion"]["enabled"] and not base["occlusion"]["enabled"]
    assert {k: v for k, v in occ.items() if k != "occlusion"} == \
        {k: v for k, v in base.items() if k != "occlusion"}


def test_in_the_data_pipeline_it_draws_from_its_own_stream(tmp_path):
    # on but never drawn (prob 0): every item is the paper's augmentations' alone, bit for
    # bit; drawn every time: the items change and still have train_points points
    from semkp import data as D
    from tests.test_data import REF, write_cohort
    files = write_cohort(tmp_path, 2)
    paper = {**A.defaults(), **{p: {**A.defaults()[p], "enabled": True} for p in A.PARTS}}
    neutral = {**paper, "occlusion": {**A.defaults()["occlusion"], "enabled": True, "prob": 0.0}}
    real = {**paper, "occlusion": {**A.defaults()["occlusion"], "enabled": True, "prob": 1.0}}
    make = lambda aug: D.ScanDataset(files, train=True, aug=aug, target=REF, train_points=64, seed=3)
    changed = 0
    for i in range(2):
        a, b, c = make(paper)[(0, i)], make(neutral)[(0, i)], make(real)[(0, i)]
        for key in ("points", "target", "camera", "keypoint_index"):
            np.testing.assert_array_equal(a[key], b[key])
        assert c["points"].shape == a["points"].shape == (64, 3)
        changed += not np.array_equal(a["points"], c["points"])
    assert changed == 2
