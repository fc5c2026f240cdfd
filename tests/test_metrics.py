"""Keypoint RMSE and PCK on hand-made predictions."""
import math

import torch

from semkp.inference.metrics import KeypointError, argmax_keypoints


def _case():
    # 1 scan, 4 points, 2 keypoints. Points on the x axis at 0, 3, 4, 10 cm.
    points = torch.tensor([[[0.0, 0, 0], [0.03, 0, 0], [0.04, 0, 0], [0.10, 0, 0]]])
    heat = torch.tensor([[[0.1, 0.0], [0.9, 0.2], [0.3, 0.1], [0.0, 0.8]]])  # argmax rows 1 and 3
    keypoints = torch.tensor([[[0.0, 0, 0], [0.04, 0, 0]]])   # true: rows 0 and 2
    return heat, points, keypoints


def test_argmax_picks_the_hottest_point_per_channel():
    heat, points, _ = _case()
    assert torch.equal(argmax_keypoints(heat, points), points[:, [1, 3]])


def test_rmse_and_pck_by_hand():
    heat, points, keypoints = _case()
    m = KeypointError(2, pck_cm=(5.0, 10.0))
    m.update(heat, points, keypoints)
    # errors 3 cm and 6 cm: RMSE sqrt((9 + 36) / 2), PCK@5 = 1/2, PCK@10 = 1
    r = m.compute()
    assert math.isclose(r["kp_rmse"].item(), math.sqrt(22.5), rel_tol=1e-5)
    assert math.isclose(r["kp_rmse_0"].item(), 3.0, rel_tol=1e-5)
    assert math.isclose(r["kp_rmse_1"].item(), 6.0, rel_tol=1e-5)
    assert r["pck5"].item() == 0.5 and r["pck10"].item() == 1.0


def test_accumulates_over_batches_like_one_big_batch():
    heat, points, keypoints = _case()
    m = KeypointError(2)
    m.update(heat, points, keypoints)
    m.update(heat, points, points[:, [0, 2]] * 0 + points[:, [1, 3]])  # perfect second scan
    r = m.compute()
    assert math.isclose(r["kp_rmse"].item(), math.sqrt(45 / 4), rel_tol=1e-5)
    assert r["pck5"].item() == 0.75
