"""The shape decoder's missing-camera reading (semkp.shape.cameras): the camera table by
hand, the expected loss of a scan's missing cameras, bad tables refused, a complete scan
decoded bit for bit as without the reading, and a scan missing cameras decoded as the
reading's two rules say."""
from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from semkp.errors import SemkpError
from semkp.shape import DecoderSettings, ShapeDecoder, ShapeModel, decode_scan
from semkp.shape.cameras import (MISSING_ALONE, MISSING_FREE, MISSING_WEIGHT, check_shares, expected_loss,
                                 fit_shares, keypoint_camera_counts, missing_mask)
from semkp.shape.decode import find_candidates, fit_searched, search

sys.path.insert(0, str(Path(__file__).parent))
from test_shape import COW, PERM, cloud_with_heat, herd  # noqa: E402


@pytest.fixture(scope="module")
def model():
    return ShapeModel.fit(herd(), PERM)


# ----------------------------------------------------------------------------- the table
def test_counts_and_shares_by_hand():
    # keypoint 0 at the origin, keypoint 1 at x = 1 m; cameras 2, 5 and 7
    kp = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    pts = np.array([[0.01, 0, 0], [0, 0.05, 0], [0, 0, -0.09],   # near keypoint 0
                    [1.0, 0.02, 0], [0.5, 0, 0],                   # near keypoint 1; near neither
                    [0, 0.099, 0]])                                # near 0, a camera not in ids
    cam = np.array([2, 2, 5, 7, 5, 9])
    ids = np.array([2, 5, 7])
    np.testing.assert_array_equal(keypoint_camera_counts(pts, cam, kp, ids), [[2, 1, 0], [0, 0, 1]])
    # a second scan where keypoint 0 sees only camera 5: the table is the mean share
    got_ids, share = fit_shares([(pts, cam, kp), (pts[[2, 3]], cam[[2, 3]], kp)])
    assert got_ids == [2, 5, 7, 9]
    np.testing.assert_allclose(share, [[(2 / 4 + 0) / 2, (1 / 4 + 1) / 2, 0, (1 / 4 + 0) / 2],
                                       [0, 0, 1, 0]])
    # no camera information (every id 0): no table
    assert fit_shares([(pts, np.zeros(len(pts), np.int64), kp)]) is None
    assert fit_shares([]) is None


def test_the_expected_loss_sums_the_missing_cameras_shares():
    ids, share = [1, 2, 3, 4], [[0.5, 0.3, 0.2, 0.0], [0.0, 0.1, 0.1, 0.8]]
    np.testing.assert_allclose(expected_loss(ids, share, [1, 1, 4, 3]), [0.3, 0.1])    # camera 2 missing
    np.testing.assert_allclose(expected_loss(ids, share, [3, 1]), [0.3, 0.9])          # 2 and 4
    np.testing.assert_array_equal(missing_mask(ids, [3, 1]), [False, True, False, True])
    assert expected_loss(ids, share, [4, 3, 2, 1]) is None       # every camera: nothing to read
    assert expected_loss(ids, share, [3, 3, 3]) is None          # one id only: ids unknown
    assert expected_loss(ids, share, [1, 2, 9]) is None          # an id the rig has not: another rig
    assert expected_loss(None, None, [1, 2]) is None and expected_loss(ids, share, None) is None
    # the ids are counted (bincount) where they are small non-negative integers, else by
    # np.unique: the same answer for every dtype
    for c in (np.array([3, 1], np.uint8), np.array([3, 1], np.int16), np.array([3.0, 1.0]),
              torch.tensor([3, 1])):
        np.testing.assert_array_equal(missing_mask(ids, c), [False, True, False, True])
    assert missing_mask(ids, np.array([-1, 3, 1])) is None       # -1: not a camera of the rig
    assert missing_mask([1, 70000], np.array([70000, 1, 1])).tolist() == [False, False]


def test_bad_tables_are_refused_in_one_line():
    with pytest.raises(SemkpError, match="camera_ids and camera_share go together"):
        check_shares([1, 2], None)
    with pytest.raises(SemkpError, match=r"camera_ids = \[2, 1\], expected two or more distinct ids, ascending"):
        check_shares([2, 1], [[0.5, 0.5]])
    with pytest.raises(SemkpError, match=r"camera_share has shape \(1, 3\), expected \(keypoints, 2 cameras\)"):
        check_shares([1, 2], [[0.2, 0.2, 0.2]])
    with pytest.raises(SemkpError, match=r"shares in \[0, 1\], each keypoint's summing to at most 1"):
        check_shares([1, 2], [[0.7, 0.7]])
    with pytest.raises(SemkpError, match="camera_share has shape"):   # through the settings too
        DecoderSettings(camera_ids=[1, 2], camera_share=[[1.0]]).check()
    with pytest.raises(SemkpError, match=r"missing_free = 0.0, .* expected each in \(0, 1\]"):
        DecoderSettings(missing_free=0.0).check()


# ----------------------------------------------------------------------------- decoding
def settings_with_table(**kw) -> DecoderSettings:
    """The decoder of a stored checkpoint (weight 0.1, tau 1e-3, the heat fit at 0.2 m)
    with a table of cameras 0-3: keypoint 1 has half its points from camera 3, keypoint 0
    nine tenths, the others none."""
    share = np.zeros((6, 4))
    share[:, 0] = 1.0
    share[1, [0, 3]] = 0.5
    share[0, [0, 3]] = [0.1, 0.9]
    kw = {"missing_cameras": True, **kw}
    return DecoderSettings(weight=0.1, missing_heat=0.05, shape_refine=1e-3, heat_fit=0.2,
                           camera_ids=[0, 1, 2, 3], camera_share=share.tolist(), **kw).check()


def test_a_scan_with_every_camera_decodes_as_without_the_reading(model):
    heat, pts, _ = cloud_with_heat(decoy_heat=0.0)
    cams = np.arange(len(pts)) % 4                      # every camera holds points
    s = settings_with_table()
    plain = decode_scan(heat, pts, model, replace(s, camera_ids=None, camera_share=None))
    for camera in (cams, None, np.zeros(len(pts), np.int64)):   # complete, no ids, unknown ids
        got = decode_scan(heat, pts, model, s, camera)
        np.testing.assert_array_equal(got.keypoints, plain.keypoints)
        assert got.energy == plain.energy and got.d2 == plain.d2


def test_refine_weights_follow_each_keypoints_loss():
    """A keypoint's weight in the joint refinement by hand: missing_weight from missing_alone
    on, missing_hit_weight from missing_free, 1 below; nothing missing: None."""
    s = DecoderSettings(missing_free=0.25, missing_alone=0.8, missing_weight=0.1, missing_hit_weight=0.5)
    np.testing.assert_array_equal(s.refine_weights(np.array([0.0, 0.249, 0.25, 0.79, 0.8, 1.0])),
                                  [1.0, 1.0, 0.5, 0.5, 0.1, 0.1])
    assert s.refine_weights(None) is None


def test_missing_cameras_read_free_peaks_and_leave_an_unsupported_keypoint_to_the_shape(model):
    """Camera 3 missing: keypoint 1 (loss 0.5 >= missing_free) fitted with the free peak,
    keypoint 0 (loss 0.9 >= missing_alone) too and weighted missing_weight in the joint
    refinement, the others as without the reading: the answer composed by hand."""
    assert (MISSING_FREE, MISSING_ALONE, MISSING_WEIGHT) == (0.25, 0.8, 0.1)
    heat, pts, _ = cloud_with_heat(decoy_heat=0.0)
    # keypoint 0's and 1's heat off-centre in a hole: their nearest points removed
    hole = (np.linalg.norm(pts.numpy() - COW[0], axis=1) < 0.04) | (np.linalg.norm(pts.numpy() - COW[1], axis=1) < 0.04)
    heat, pts = heat[~hole], pts[~hole]
    cams = np.arange(len(pts)) % 3                      # cameras 0-2 hold points, 3 none
    s = settings_with_table()
    got = decode_scan(heat, pts, model, s, cams)
    s0 = replace(s, shape_refine=0.0)
    d = search(find_candidates(heat, pts, s0), model, s0)
    local = fit_searched(heat, pts, d.keypoints, d.placed, 0.2, "local")
    free = fit_searched(heat, pts, d.keypoints, d.placed, 0.2, "free")
    X = local.copy()
    X[[0, 1]] = free[[0, 1]]
    want = model.map_refine(X, 1e-3, weights=np.array([0.1, 1, 1, 1, 1, 1]))
    np.testing.assert_allclose(got.keypoints, want, atol=1e-9)
    assert not np.allclose(got.keypoints, decode_scan(heat, pts, model, s, None).keypoints)
    # the reading switched off: as without it
    off = decode_scan(heat, pts, model, replace(s, missing_cameras=False), cams)
    np.testing.assert_array_equal(off.keypoints, decode_scan(heat, pts, model, s, None).keypoints)
    # the search, its energy and d2 (the plausibility) are the reading's too: unchanged
    assert got.energy == d.energy and got.d2 == d.d2
    # through ShapeDecoder, batched, with a (B, n) tensor of ids
    dec = ShapeDecoder(model, s)
    kp = dec.keypoints(heat[None], pts[None], camera=torch.from_numpy(cams)[None])
    np.testing.assert_allclose(kp[0].numpy(), want, atol=1e-6)
    assert s.read_cameras(cams)[0] == [3] and s.read_cameras(np.arange(len(pts)) % 4)[0] == []
    assert replace(s, missing_cameras=False).read_cameras(cams)[0] is None
    assert got.missing_cameras == [3] and off.missing_cameras is None   # the Decoded says so too
    with pytest.raises(SemkpError, match="camera_share has 6 keypoints, the heat 5"):
        decode_scan(heat[:, :5], pts, ShapeModel.fit(herd()[:, :5], [4, 3, 2, 1, 0]), s, cams)
    with pytest.raises(SemkpError, match="camera ids for 2 scans, the heat has 1"):
        dec.keypoints(heat[None], pts[None], camera=np.zeros((2, len(pts)), np.int64))
    # missing_hit_weight: the hit keypoint 1 (loss 0.5, under missing_alone) weighted so too
    hit = decode_scan(heat, pts, model, replace(s, missing_hit_weight=0.25), cams)
    np.testing.assert_allclose(hit.keypoints, model.map_refine(X, 1e-3, weights=np.array([0.1, 0.25, 1, 1, 1, 1])),
                               atol=1e-9)
    np.testing.assert_array_equal(decode_scan(heat, pts, model, replace(s, missing_hit_weight=0.25), None).keypoints,
                                  decode_scan(heat, pts, model, s, None).keypoints)   # nothing missing: unchanged
    with pytest.raises(SemkpError, match="missing_hit_weight = 0.0, expected each in"):
        replace(s, missing_hit_weight=0.0).check()
    # a checkpoint whose fit blends keeps its blend; the unsupported keypoint is still weighted
    b = settings_with_table(heat_fit_peak="blend", heat_fit_share=0.5)
    blend = fit_searched(heat, pts, d.keypoints, d.placed, 0.2, "blend", share=0.5)
    np.testing.assert_allclose(decode_scan(heat, pts, model, b, cams).keypoints,
                               model.map_refine(blend, 1e-3, weights=np.array([0.1, 1, 1, 1, 1, 1])), atol=1e-9)
    # on by default where the table is stored; switched off, the table changes nothing
    assert DecoderSettings().missing_cameras is True
    quiet = settings_with_table(missing_cameras=False)
    np.testing.assert_array_equal(decode_scan(heat, pts, model, quiet, cams).keypoints,
                                  decode_scan(heat, pts, model, s, None).keypoints)


def test_the_switch_is_refused_unless_true_or_false(model):
    from semkp.inference.predictor import Predictor
    from semkp.scan import CATTLE
    p = Predictor(net=None, schema=CATTLE, meta={}, device=torch.device("cpu"), n_points=100,
                  min_points=10, decoder=ShapeDecoder(model, settings_with_table()))
    assert p.missing_cameras is True
    p.set_decoder_overrides(missing_cameras="false")
    assert p.missing_cameras is False
    p.set_missing_cameras("true")
    assert p.missing_cameras is True
    p.set_missing_cameras(False)
    assert p.missing_cameras is False and p.decoder.settings.missing_cameras is False
    p.set_missing_cameras(None)                       # null keeps it
    assert p.missing_cameras is False
    with pytest.raises(SemkpError, match="missing_cameras=maybe: expected true or false"):
        p.set_missing_cameras("maybe")
    p.decoder = ShapeDecoder(model, replace(settings_with_table(), camera_ids=None, camera_share=None))
    assert p.missing_cameras is None                  # no table: nothing to read


def test_tta_reads_the_cameras_on_its_unmirrored_views_only():
    """A mirrored view's right side is the animal's left, so the camera table's keypoints
    would be the wrong ones: predict_views gives the camera ids to the views as they are
    and to the averaged heat, never to a mirrored view."""
    from semkp.inference.tta import predict_views
    from semkp.scan import CATTLE

    class Recorder:
        schema = CATTLE

        def __init__(self):
            self.calls = []

        def predict(self, points, method="auto", radius=0.03, camera=None):
            self.calls.append(None if camera is None else np.asarray(camera).copy())
            n = len(points)
            return {"heat": np.full((n, 6), 0.5, np.float32), "keypoints": np.zeros((6, 3), np.float32),
                    "confidence": np.full(6, 0.5), "peak": np.zeros(6, np.int64)}

        def keypoints_of(self, heat, points, method="auto", radius=0.03, camera=None):
            self.calls.append(None if camera is None else np.asarray(camera).copy())
            return {"keypoints": np.zeros((6, 3), np.float32), "method": "refined", "plausibility": None,
                    "shape_d2": None, "placed": np.zeros(6, bool), "missing_cameras": None}

    pts = np.random.default_rng(0).uniform(-1, 1, (200, 3)).astype(np.float32)
    cams = np.arange(200) % 17
    rec = Recorder()
    predict_views(rec, pts, k=4, mirror=True, seed=1, name="x", camera=cams)
    first, v1, v2, v3, final = rec.calls
    np.testing.assert_array_equal(first, cams)
    np.testing.assert_array_equal(final, cams)
    assert v1 is None and v3 is None                                   # the mirrored views
    assert v2 is not None and len(v2) == 180 and set(v2) <= set(cams)  # a 90 % subset, as it is
