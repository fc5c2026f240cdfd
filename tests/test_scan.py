import numpy as np
import pytest
from omegaconf import OmegaConf

from semkp.errors import SemkpError
from semkp.scan import CATTLE, KeypointSchema, Scan


def test_cattle_yaml_matches_builtin_schema():
    cfg = OmegaConf.load("conf/keypoints/cattle.yaml")
    schema = KeypointSchema.from_config(cfg)
    assert schema == CATTLE
    assert schema.flip_permutation == (5, 4, 2, 3, 1, 0)
    assert schema.mirror_name("right_rear_leg") == "left_rear_leg"


@pytest.mark.parametrize("perm, msg", [
    ([5, 4, 2, 3, 1], "has 5 entries for 6 names"),
    ([5, 4, 2, 3, 1, 1], "is not a permutation"),
    ([4, 5, 2, 3, 0, 1], "expected 'left_rear_leg'"),        # involution, wrong twins
    ([1, 2, 0, 3, 4, 5], "is not an involution"),
    ([0, 1, 2, 3, 4, 5], "expected 'left_rear_leg'"),        # identity keeps right as right
])
def test_bad_flip_permutation_is_refused(perm, msg):
    with pytest.raises(SemkpError, match=msg):
        KeypointSchema(names=CATTLE.names, flip_permutation=perm)


def test_schema_for_another_animal_is_just_config():
    s = KeypointSchema(names=("head", "left_ear", "right_ear"), flip_permutation=(0, 2, 1))
    assert s.m == 3


def test_scan_checks_lengths_and_select_remaps_keypoints():
    pts = np.arange(30, dtype=float).reshape(10, 3)
    scan = Scan(points=pts, keypoint_index=[2, 7], keypoints=pts[[2, 7]],
                camera=np.arange(10) % 3, geodesic=np.zeros((10, 2)))
    sub = scan.select(scan.camera != 1)          # drops rows 1, 4, 7
    assert sub.n == 7
    assert sub.keypoint_index.tolist() == [1, -1]  # 7 was dropped
    np.testing.assert_array_equal(sub.points[1], pts[2])
    with pytest.raises(SemkpError, match="camera has 9 entries for 10 points"):
        Scan(points=pts, keypoint_index=[0], keypoints=pts[:1], camera=np.zeros(9))
    with pytest.raises(SemkpError, match="NaN or inf"):
        Scan(points=np.full((3, 3), np.nan), keypoint_index=[0], keypoints=np.zeros((1, 3)))
