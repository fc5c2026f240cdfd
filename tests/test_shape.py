"""semkp.shape: the keypoint shape model's invariances, the decoder's exact search, the
placement of an unsupported keypoint, the weight chosen on validation, and the checkpoint
round trip."""
from __future__ import annotations

import itertools
import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from semkp.errors import SemkpError
from semkp.inference.keypoints import extract_keypoints, resolve_method
from semkp.inference.metrics import KeypointError
from semkp.scan import CATTLE
from semkp.shape import DecoderSettings, ShapeDecoder, ShapeModel, decode_scan
from semkp.shape.decode import HEAT_EPS, Candidates, configuration_energy, find_candidates, search
from semkp.shape.fit import SHAPE_REFINE_GRID, choose_settings, read_annotation_folder
from semkp.shape.model import mirror, similarity_align

PERM = CATTLE.flip_permutation
# a cow-like configuration in the rig frame (m): right/left leg tops, hip, neck
COW = np.array([[0.61, 0.55, -0.70], [0.62, -0.33, -0.72], [0.85, 0.70, 0.00],
                [0.85, -0.60, 0.02], [1.08, -0.33, -0.72], [1.09, 0.55, -0.70]])


def herd(n=200, seed=0, sd=0.02):
    rng = np.random.default_rng(seed)
    K = COW + rng.normal(0, sd, (n, 6, 3))
    s = rng.uniform(0.9, 1.1, n)[:, None, None]
    c = K.mean(1, keepdims=True)
    return (K - c) * s + c


def yaw(X, deg):
    a = np.radians(deg)
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    return X @ R.T


@pytest.fixture(scope="module")
def model():
    return ShapeModel.fit(herd(), PERM)


# ----------------------------------------------------------------------------- the model
def test_score_ignores_position_heading_size_and_side(model):
    d = model.d2(COW)
    assert d < 1.0  # the herd's mean shape
    moved = yaw(COW, 40.0) * 1.3 + np.array([2.0, -1.0, 0.5])
    assert model.d2(moved) == pytest.approx(d, rel=1e-9, abs=1e-9)
    # the mirror image with left and right relabelled is the same animal
    assert model.d2(mirror(COW, PERM)) == pytest.approx(d, abs=1e-9)
    # mirrored WITHOUT relabelling: the left legs on the right, not an animal
    flipped = COW * np.array([-1.0, 1.0, 1.0])
    assert model.d2(flipped) > 100 * max(d, 0.1)
    # pitch is not free: the animal upside down is not one
    assert model.d2(COW * np.array([1.0, 1.0, -1.0])) > 100 * max(d, 0.1)


def test_alignment_is_exact_for_a_similar_copy():
    X = yaw(COW, 25.0) * 0.8 + 3.0
    mean = (COW - COW.mean(0)) / np.linalg.norm(COW - COW.mean(0))
    _, r, _ = similarity_align(X, mean)
    np.testing.assert_allclose(r, 0.0, atol=1e-12)


def test_a_keypoint_off_its_place_costs_more_the_farther(model):
    d = []
    for off in (0.0, 0.05, 0.10, 0.20):
        X = COW.copy()
        X[1, 1] -= off  # the right front leg top moved forwards
        d.append(model.d2(X))
    assert d == sorted(d) and d[-1] > 50 * d[0]


def test_a_missing_keypoint_is_placed_where_the_others_say():
    exact = ShapeModel.fit(np.stack([yaw(COW, a) * s for a, s in ((0, 1), (10, 1.1), (-5, 0.9),
                                                                  (20, 1.0))]), PERM)
    X = yaw(COW, 33.0) * 1.2 + np.array([0.3, 0.2, -0.1])
    for j in range(6):
        Y = X.copy()
        Y[j] = [9.0, 9.0, 9.0]  # whatever is there is ignored
        np.testing.assert_allclose(exact.place_missing(Y, j), X[j], atol=2e-3)


def test_meta_round_trip_and_bad_input(model):
    back = ShapeModel.from_meta(json.loads(json.dumps(model.to_meta())))
    X = herd(5, seed=3)
    np.testing.assert_allclose(back.d2(X), model.d2(X))
    with pytest.raises(SemkpError, match="kind 'other'"):
        ShapeModel.from_meta({"kind": "other"})
    with pytest.raises(SemkpError, match="at least 3 needed"):
        ShapeModel.fit(herd(2), PERM)
    with pytest.raises(SemkpError, match="NaN"):
        ShapeModel.fit(np.full((5, 6, 3), np.nan), PERM)
    with pytest.raises(SemkpError, match=r"expected \(N, m, 3\)"):
        ShapeModel.fit(np.zeros((5, 6)), PERM)


def test_build_widening_forgives_a_wider_animal_not_a_moved_leg():
    """build_sigma 0.1: one herd shape (no herd variation at all, a small floor) widened by
    a per-axis scale of sd 0.1. An animal 10 % wider, longer or deeper for its size is one
    sd of one axis: d2 near 2/3 (the isotropic part of three per-axis scales is the free
    size, so a single axis' sd-step keeps 2 of its 3 parts), where the herd alone charges
    it the floor's hundreds; a leg top 10 cm off is no scaling and still costs hundreds."""
    K = np.repeat(COW[None], 10, 0)
    herd_only = ShapeModel.fit(K, PERM, floor=3e-3)
    wide = ShapeModel.fit(K, PERM, floor=3e-3, build_sigma=0.1)
    c = COW.mean(0)
    for axis in range(3):
        f = np.ones(3)
        f[axis] = 1.1
        X = (COW - c) * f + c
        assert 0.4 < wide.d2(X) < 1.0
        assert herd_only.d2(X) > 80.0
    Y = COW.copy()
    Y[1, 1] -= 0.10
    assert wide.d2(Y) > 250.0 and herd_only.d2(Y) > 250.0
    assert wide.d2(COW) < 0.01  # the herd shape itself (the mean moves by second-order terms only)
    # 0 is the herd's own model, exactly; the value survives the checkpoint's meta
    np.testing.assert_array_equal(ShapeModel.fit(K, PERM, floor=3e-3, build_sigma=0.0).patterns[0]["precision"],
                                  herd_only.patterns[0]["precision"])
    back = ShapeModel.from_meta(json.loads(json.dumps(wide.to_meta())))
    assert back.build_sigma == 0.1 and back.d2(Y) == pytest.approx(wide.d2(Y))
    old = {k: v for k, v in herd_only.to_meta().items() if k != "build_sigma"}
    assert ShapeModel.from_meta(old).build_sigma == 0.0  # a checkpoint from before it
    with pytest.raises(SemkpError, match="build_sigma = -0.1"):
        ShapeModel.fit(K, PERM, build_sigma=-0.1)


def fixed_alignment_energy(X, O, model, tau, transform):
    """|X - O|^2 + tau * d2 with the alignment held at `transform` (written out by hand,
    not through map_refine's matrices): the energy one solve of map_refine minimises."""
    scale, cos, sin, _, mc = transform
    R = np.array([[cos, -sin, 0.0], [sin, cos, 0.0], [0.0, 0.0, 1.0]])
    r = (scale * (X - X.mean(0)) @ R.T + mc - model.mean).reshape(-1)
    return float(np.sum((X - O) ** 2) + tau * r @ model.patterns[0]["precision"] @ r)


def test_joint_refinement_solves_its_equations_and_keeps_a_perfect_animal(model):
    # an animal of exactly the mean shape (anywhere, any heading, any size) has d2 = 0
    # and nothing to gain: it stays, however strong the prior
    X = yaw(model.mean, 30.0) * 1.7 + np.array([0.4, -0.2, 0.1])
    assert model.d2(X) == pytest.approx(0.0, abs=1e-18)
    np.testing.assert_allclose(model.map_refine(X, 0.01), X, atol=1e-12)
    O = COW + np.random.default_rng(5).normal(0.0, 0.03, COW.shape)
    assert np.array_equal(model.map_refine(O, 0.0), O)           # tau 0: the keypoints as given
    # one solve is the exact minimum of the fixed-alignment energy: zero gradient
    tau = 1e-3
    X1 = model.map_refine(O, tau, iterations=1)
    tr = similarity_align(O, model.mean)[2]
    h = 1e-6
    grad = np.zeros(X1.size)
    for i in range(X1.size):
        e = np.zeros(X1.size)
        e[i] = h
        grad[i] = (fixed_alignment_energy(X1 + e.reshape(X1.shape), O, model, tau, tr)
                   - fixed_alignment_energy(X1 - e.reshape(X1.shape), O, model, tau, tr)) / (2 * h)
    np.testing.assert_allclose(grad, 0.0, atol=1e-7)
    assert fixed_alignment_energy(X1, O, model, tau, tr) < fixed_alignment_energy(O, O, model, tau, tr)
    # the stronger the prior, the more animal-like the result, the farther it moves
    d2 = [model.d2(model.map_refine(O, t)) for t in (0.0, 1e-4, 1e-3, 1e-2)]
    assert d2 == sorted(d2, reverse=True) and d2[-1] < 0.5 * d2[0]
    # vectorised over configurations: a stack decodes as each alone
    stack = np.stack([O, yaw(O, 20.0) * 1.1, COW])
    np.testing.assert_allclose(model.map_refine(stack, tau),
                               np.stack([model.map_refine(x, tau) for x in stack]), atol=1e-12)


def test_joint_refinement_moves_a_keypoint_off_its_place_back():
    exact = ShapeModel.fit(herd(200, sd=0.005), PERM)
    X = yaw(COW, 15.0) + np.array([0.2, 0.1, 0.0])
    O = X.copy()
    O[1, 1] -= 0.08      # the right front leg top 8 cm forwards, the others where they are
    Y = exact.map_refine(O, 1e-3)
    before, after = np.linalg.norm(O - X, axis=1), np.linalg.norm(Y - X, axis=1)
    assert after[1] < 0.5 * before[1]                 # pulled most of the way back
    # a Gaussian prior shares the error out: the others move a little towards it (the
    # model cannot tell which keypoint is wrong), but the configuration's error falls
    assert after[[0, 2, 3, 4, 5]].max() < 0.03
    assert np.sqrt(np.mean(after ** 2)) < 0.6 * np.sqrt(np.mean(before ** 2))
    # per-keypoint weights: all 1 is the unweighted solve; the wrong keypoint weighted
    # near 0 is left to the others, so it comes back almost exactly and they stay put
    np.testing.assert_allclose(exact.map_refine(O, 1e-3, weights=np.ones(6)), Y, atol=1e-12)
    w = np.ones(6)
    w[1] = 1e-4
    weighted = np.linalg.norm(exact.map_refine(O, 1e-3, weights=w) - X, axis=1)
    assert weighted[1] < 0.1 * before[1] and weighted[1] < after[1]
    assert weighted[[0, 2, 3, 4, 5]].max() < after[[0, 2, 3, 4, 5]].max()
    with pytest.raises(SemkpError, match=r"shape_refine = -0.1, expected >= 0 \(m\^2\)"):
        DecoderSettings(shape_refine=-0.1).check()


# ----------------------------------------------------------------------------- decoding
def cloud_with_heat(decoy_heat=0.95, seed=0, n=4000):
    """A random cloud holding the 6 keypoints, Gaussian heat around each, and a hotter
    decoy 30 cm ahead of the right front leg top in that keypoint's channel."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform([0.4, -0.8, -0.8], [1.3, 1.0, 0.1], (n, 3))
    pts[:6] = COW
    decoy = COW[1] + [0.0, -0.30, 0.0]
    pts[6] = decoy
    heat = np.stack([0.8 * np.exp(-(np.linalg.norm(pts - COW[j], axis=1) / 0.1) ** 2)
                     for j in range(6)], 1)
    heat[:, 1] = np.maximum(heat[:, 1], decoy_heat * np.exp(-(np.linalg.norm(pts - decoy, axis=1) / 0.1) ** 2))
    return torch.tensor(heat, dtype=torch.float32), torch.tensor(pts, dtype=torch.float32), decoy


def test_the_shape_term_rejects_a_hotter_look_alike(model):
    heat, pts, decoy = cloud_with_heat()
    alone = decode_scan(heat, pts, model, DecoderSettings(weight=0.0))
    assert np.linalg.norm(alone.keypoints[1] - decoy) < 0.02  # each keypoint alone: the decoy
    # the argmax and refined extractions take the decoy too
    assert np.linalg.norm(extract_keypoints(heat[None], pts[None], "refined")[0, 1].numpy() - decoy) < 0.02
    both = decode_scan(heat, pts, model, DecoderSettings(weight=1.0))
    assert np.linalg.norm(both.keypoints - COW, axis=1).max() < 0.02
    assert not both.placed.any() and both.d2 < alone.d2
    assert (both.index[both.index >= 0] < len(pts)).all()


def test_weight_zero_decodes_a_plateau_peak_as_refined(model):
    """A peak shared by several points (KPConv gives every point of a grid cell the same
    heat): the first mode is the plateau's first row, as torch.argmax takes it, so with
    weight 0 the decoder returns exactly `refined`'s keypoints."""
    heat, pts, _ = cloud_with_heat(decoy_heat=0.0)
    rng = np.random.default_rng(3)
    for j in range(6):  # ten far-apart rows tie at each channel's peak value
        rows = rng.choice(np.arange(10, len(pts)), 10, replace=False)
        heat[rows, j] = heat[:, j].max()
        assert int((heat[:, j] == heat[:, j].max()).sum()) >= 10
    got = decode_scan(heat, pts, model, DecoderSettings(weight=0.0, missing_heat=1e-4))
    want = extract_keypoints(heat[None], pts[None], "refined")[0].numpy()
    np.testing.assert_allclose(got.keypoints, want, atol=1e-6)
    assert list(got.index) == heat.argmax(0).tolist()


def test_the_plausibility_is_the_decoded_configurations_energy(model):
    """Energy = sum_j -log heat of the chosen point + weight * d2 / 2, by hand; an
    argmax configuration scored by ShapeDecoder.score the same way."""
    heat, pts, decoy = cloud_with_heat()
    s = DecoderSettings(weight=1.0)
    d = decode_scan(heat, pts, model, s)
    assert not d.placed.any()
    chosen = heat.numpy()[d.index, np.arange(6)].astype(np.float64)
    assert d.energy == pytest.approx(-np.log(chosen).sum() + 0.5 * model.d2(d.keypoints), rel=1e-6)
    assert d.d2 == pytest.approx(model.d2(d.keypoints), rel=1e-9)
    # the argmax takes the decoy (heat 0.95) for the front leg: hotter, but no animal
    kp = extract_keypoints(heat[None], pts[None], "argmax")[0].numpy().astype(np.float64)
    peak = heat.numpy().max(0).astype(np.float64)
    energy, d2 = ShapeDecoder(model, s).score(kp, peak)
    assert d2 == pytest.approx(model.d2(kp), rel=1e-9)
    assert energy == pytest.approx(-np.log(peak).sum() + 0.5 * d2, rel=1e-9)
    assert energy > d.energy  # the decoder's answer is the more plausible one
    # heat at or below HEAT_EPS is charged as HEAT_EPS (the energy stays finite)
    assert configuration_energy(np.zeros(6), 0.0, s) == pytest.approx(-6 * np.log(HEAT_EPS))


def test_a_keypoint_without_heat_support_is_placed_from_the_others(model):
    heat, pts, _ = cloud_with_heat(decoy_heat=0.0)
    # the neck's cameras are gone: its channel is weak and peaks 50 cm away
    far = COW[3] + [0.0, 0.5, -0.3]
    heat[:, 3] = torch.tensor(0.15 * np.exp(-(np.linalg.norm(pts.numpy() - far, axis=1) / 0.1) ** 2),
                              dtype=torch.float32)
    d = decode_scan(heat, pts, model, DecoderSettings(weight=1.0, missing_heat=0.3))
    assert d.placed.tolist() == [False, False, False, True, False, False] and d.index[3] == -1
    assert np.linalg.norm(d.keypoints[3] - COW[3]) < 0.04


def brute_force(c: Candidates, model, s):
    """Every combination with at most one placed keypoint, scored one by one."""
    miss = -np.log(s.missing_heat)
    best = (np.inf, None)
    opts = [list(range(len(u))) + [-1] for u in c.unary]
    for combo in itertools.product(*opts):
        if sum(o == -1 for o in combo) > 1:
            continue
        X = np.stack([c.positions[j][o] if o >= 0 else np.zeros(3) for j, o in enumerate(combo)])
        u = sum(c.unary[j][o] if o >= 0 else miss for j, o in enumerate(combo))
        if -1 in combo:
            j = combo.index(-1)
            X[j] = model.place_missing(X, j)
        e = u + s.weight * 0.5 * model.d2(X)
        if e < best[0]:
            best = (e, X)
    return best


@pytest.mark.parametrize("seed", range(4))
def test_branch_and_bound_finds_the_exact_minimum(model, seed):
    rng = np.random.default_rng(seed)
    k = [3, 2, 3, 2, 3, 2]
    cands = Candidates(
        positions=[COW[j] + rng.normal(0, 0.08, (k[j], 3)) for j in range(6)],
        index=[np.arange(k[j]) for j in range(6)],
        unary=[np.sort(rng.uniform(0.1, 2.5, k[j])) for j in range(6)],
        peak=np.ones(6))
    s = DecoderSettings(weight=float(rng.choice([0.1, 1.0, 3.0])), missing_heat=0.1)
    e, X = brute_force(cands, model, s)
    got = search(cands, model, s)
    assert got.energy == pytest.approx(e, rel=1e-9)
    np.testing.assert_allclose(got.keypoints, X, atol=1e-9)


def test_choose_settings_takes_the_weakest_setting_as_good_as_the_best():
    scans = [cloud_with_heat(seed=s)[:2] + (COW,) for s in range(3)]
    model, settings, report = choose_settings(herd(), PERM, scans, weights=(0.0, 0.3, 1.0, 3.0),
                                              missing_heats=(1e-3, 0.05), shape_refines=SHAPE_REFINE_GRID)
    rmse = report["val_rmse_cm"]
    assert rmse["w=0,missing=0.001"] > rmse["w=1,missing=0.001"]  # alone, every scan takes the decoy
    best = min(rmse.values())
    ok = [(float(k.split(",")[0][2:]), float(k.split("=")[2])) for k, r in rmse.items()
          if r <= best * 1.01]
    w = min(w for w, _ in ok)
    assert (settings.weight, settings.missing_heat) == (w, max(m for v, m in ok if v == w))
    assert settings.weight > 0
    # the floor is the network's own error (here the refined decoy: ~30 cm on 1 of 6
    # keypoints) over the herd's size, clipped
    assert model.floor == report["floor"] and 0.01 <= model.floor <= 0.08
    # then the joint refinement's variance, the smallest within 1 % of its best
    by_tau = {float(k): r for k, r in report["val_rmse_cm_by_shape_refine"].items()}
    assert set(by_tau) == {0.0, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3}
    assert settings.shape_refine == min(t for t, r in by_tau.items() if r <= min(by_tau.values()) * 1.01)
    assert report["shape_refine"] == settings.shape_refine
    fixed, off, _ = choose_settings(herd(), PERM, scans, floor=0.03, weights=(1.0,), missing_heats=(0.01,),
                                    shape_refines=(0.0,), heat_fits=(0.0,))
    assert fixed.floor == 0.03 and off.shape_refine == 0.0 and off.heat_fit == 0.0


def test_choose_settings_takes_the_smallest_heat_fit_radius_as_good_as_the_best():
    """tau first, on the searched keypoints as they are; then at it the smallest heat fit
    radius within 1 % of the best."""
    scans = [cloud_with_heat(decoy_heat=0.0, seed=s)[:2] + (COW,) for s in range(3)]
    grid = (0.0, 0.1, 0.2)
    _, settings, report = choose_settings(herd(), PERM, scans, weights=(0.1,), missing_heats=(0.05,),
                                          shape_refines=(0.0, 1e-3), heat_fits=grid)
    _, no_fit, no_fit_report = choose_settings(herd(), PERM, scans, weights=(0.1,), missing_heats=(0.05,),
                                               shape_refines=(0.0, 1e-3), heat_fits=(0.0,))
    assert settings.shape_refine == no_fit.shape_refine  # the fit does not move tau
    assert report["val_rmse_cm_by_shape_refine"] == no_fit_report["val_rmse_cm_by_shape_refine"]
    by_r = {float(k): v for k, v in report["val_rmse_cm_by_heat_fit"].items()}
    assert set(by_r) == set(grid)
    assert by_r[0.0] == pytest.approx(report["val_rmse_cm_by_shape_refine"][f"{settings.shape_refine:g}"])
    assert settings.heat_fit == report["heat_fit"] == min(r for r, v in by_r.items()
                                                          if v <= min(by_r.values()) * 1.01)
    assert no_fit.heat_fit == 0.0


def test_choose_settings_chooses_tau_again_on_the_fitted_keypoints():
    """With refine_after_fit, after the radius: tau again, the smallest within 1 % of the best validation RMSE of
    the refinement of the fitted keypoints (by hand here), and the lost keypoint's weight
    scaled by tau_after / tau_first, so its variance stays tau_first / missing_weight."""
    from semkp.shape.decode import fit_searched
    from semkp.shape.fit import rmse_cm
    scans = [cloud_with_heat(decoy_heat=0.0, seed=s)[:2] + (COW,) for s in range(3)]
    grid = (1e-4, 1e-3, 1e-2)
    kw = dict(weights=(0.1,), missing_heats=(0.05,), shape_refines=grid, heat_fits=(0.0, 0.2))
    model, settings, report = choose_settings(herd(), PERM, scans, refine_after_fit=True, **kw)
    _, default, default_report = choose_settings(herd(), PERM, scans, **kw)
    first = report["shape_refine_first"]
    # off (the default): the first tau and the stored weight, the scores reported alike
    assert default.shape_refine == first and default.missing_weight == 0.1 and not default_report["refine_after_fit"]
    assert default_report["val_rmse_cm_by_shape_refine_after_fit"] == report["val_rmse_cm_by_shape_refine_after_fit"]
    assert first == min(t for t, r in ((float(k), v) for k, v in report["val_rmse_cm_by_shape_refine"].items())
                        if r <= min(report["val_rmse_cm_by_shape_refine"].values()) * 1.01)
    s0 = replace(settings, shape_refine=0.0, heat_fit=0.0)
    truth = np.stack([k for _, _, k in scans])
    X = []
    for h, p, _ in scans:
        d = search(find_candidates(h, p, s0), model, s0)
        X.append(fit_searched(h, p, d.keypoints, d.placed, settings.heat_fit) if settings.heat_fit > 0
                 else d.keypoints)
    by_hand = {t: rmse_cm(model.map_refine(np.stack(X), t), truth) for t in grid}
    assert {float(k): v for k, v in report["val_rmse_cm_by_shape_refine_after_fit"].items()} == pytest.approx(by_hand)
    after = min(t for t, r in by_hand.items() if r <= min(by_hand.values()) * 1.01)
    assert settings.shape_refine == report["shape_refine"] == after
    # with 0 in the grid and within the tolerance, the smallest positive tau is taken (0
    # would switch the refinement off for the lost and hit keypoints too)
    _, with0, r0 = choose_settings(herd(), PERM, scans, refine_after_fit=True,
                                   **{**kw, "shape_refines": (0.0,) + grid})
    by0 = {float(k): v for k, v in r0["val_rmse_cm_by_shape_refine_after_fit"].items()}
    pos = {t: v for t, v in by0.items() if t > 0}
    assert 0.0 in by0 and with0.shape_refine == min(t for t, v in pos.items() if v <= min(pos.values()) * 1.01) > 0
    assert settings.missing_weight == report["missing_weight"] == pytest.approx(min(1.0, 0.1 * after / first))
    assert settings.shape_refine / settings.missing_weight == pytest.approx(first / 0.1) or settings.missing_weight == 1.0
    assert DecoderSettings.from_meta(settings.to_meta()) == settings
    # without refine_hit_first a hit keypoint keeps weight 1; with it, the first tau's variance
    assert settings.missing_hit_weight == report["missing_hit_weight"] == 1.0 and not report["refine_hit_first"]
    assert default.missing_hit_weight == 1.0
    _, hit, hit_report = choose_settings(herd(), PERM, scans, refine_after_fit=True, refine_hit_first=True, **kw)
    assert hit_report["refine_hit_first"] and hit.shape_refine == after and hit.missing_weight == settings.missing_weight
    assert hit.missing_hit_weight == hit_report["missing_hit_weight"] == pytest.approx(min(1.0, after / first))
    # asked for without refine_after_fit it changes nothing
    _, alone, _ = choose_settings(herd(), PERM, scans, refine_hit_first=True, **kw)
    assert alone == default


def test_choose_settings_with_the_peak_hole_stores_each_keypoints_reference_support():
    """The radius is chosen as with the local peak; then each keypoint's reference is the
    median over the validation scans of the points within 8 cm of its fitted place, and
    the stored settings decode with it (and survive the checkpoint's meta)."""
    from semkp.shape.decode import fit_searched
    from semkp.shape.heat_fit import support_counts
    scans = [cloud_with_heat(decoy_heat=0.0, seed=s)[:2] + (COW,) for s in range(3)]
    kw = dict(weights=(0.1,), missing_heats=(0.05,), shape_refines=(0.0, 1e-3), heat_fits=(0.0, 0.1, 0.2))
    _, local, local_report = choose_settings(herd(), PERM, scans, **kw)
    model, hole, report = choose_settings(herd(), PERM, scans, base=DecoderSettings(heat_fit_peak="hole"), **kw)
    assert hole.heat_fit == local.heat_fit > 0 and hole.shape_refine == local.shape_refine
    assert report["val_rmse_cm_by_heat_fit"] == local_report["val_rmse_cm_by_heat_fit"]
    s0 = replace(hole, shape_refine=0.0, heat_fit=0.0)
    counts = []
    for h, p, _ in scans:
        d = search(find_candidates(h, p, s0), model, s0)
        X = fit_searched(h, p, d.keypoints, d.placed, hole.heat_fit)
        counts.append(support_counts(p[None], torch.from_numpy(X)[None])[0].numpy())
    assert hole.support_ref == report["support_ref"] == list(np.median(counts, 0))
    assert hole.heat_fit_peak == "hole" and "support_ref" not in local_report
    assert DecoderSettings.from_meta(hole.to_meta()) == hole
    decoded = decode_scan(scans[0][0], scans[0][1], model, hole)
    assert np.isfinite(decoded.keypoints).all()


def test_choose_settings_with_the_peak_blend_takes_the_share_with_the_lowest_validation_rmse():
    """The radius is chosen as with the local peak; then every share of the grid is scored
    on the blend of the two fits (recomputed here by hand), the lowest one kept, and the
    stored settings decode with it (and survive the checkpoint's meta)."""
    from semkp.shape.decode import fit_searched
    from semkp.shape.fit import rmse_cm
    scans = [cloud_with_heat(decoy_heat=0.0, seed=s)[:2] + (COW,) for s in range(3)]
    kw = dict(weights=(0.1,), missing_heats=(0.05,), shape_refines=(0.0, 1e-3), heat_fits=(0.0, 0.1, 0.2))
    _, local, local_report = choose_settings(herd(), PERM, scans, **kw)
    model, blend, report = choose_settings(herd(), PERM, scans, base=DecoderSettings(heat_fit_peak="blend"),
                                           share_grid=(0.0, 0.5, 1.0), **kw)
    assert blend.heat_fit == local.heat_fit > 0 and blend.shape_refine == local.shape_refine
    assert report["val_rmse_cm_by_heat_fit"] == local_report["val_rmse_cm_by_heat_fit"]
    s0 = replace(blend, shape_refine=0.0, heat_fit=0.0)
    truth = np.stack([k for _, _, k in scans])
    by_hand = {}
    for a in (0.0, 0.5, 1.0):
        X = []
        for h, p, _ in scans:
            d = search(find_candidates(h, p, s0), model, s0)
            lo = fit_searched(h, p, d.keypoints, d.placed, blend.heat_fit)
            fr = fit_searched(h, p, d.keypoints, d.placed, blend.heat_fit, "blend", share=1.0)
            X.append((1 - a) * lo + a * fr)
        by_hand[a] = rmse_cm(model.map_refine(np.stack(X), blend.shape_refine), truth)
    assert {float(k): v for k, v in report["val_rmse_cm_by_share"].items()} == pytest.approx(by_hand)
    assert by_hand[0.0] == pytest.approx(local_report["val_rmse_cm_by_heat_fit"][f"{local.heat_fit:g}"])
    assert blend.heat_fit_share == report["heat_fit_share"] == min(by_hand, key=lambda a: (by_hand[a], a))
    assert blend.heat_fit_peak == "blend" and "heat_fit_share" not in local_report
    assert DecoderSettings.from_meta(blend.to_meta()) == blend
    assert np.isfinite(decode_scan(scans[0][0], scans[0][1], model, blend).keypoints).all()


def test_decoder_meta_round_trip_and_method_resolution(model):
    dec = ShapeDecoder(model, DecoderSettings(weight=0.3))
    back = ShapeDecoder.from_meta(json.loads(json.dumps(dec.to_meta())))
    heat, pts, _ = cloud_with_heat()
    np.testing.assert_allclose(back.keypoints(heat[None], pts[None]).numpy(),
                               dec.keypoints(heat[None], pts[None]).numpy())
    assert resolve_method("auto", dec) == "shape" and resolve_method("auto", None) == "refined"
    with pytest.raises(SemkpError, match="carries no keypoint shape model"):
        resolve_method("shape", None)
    with pytest.raises(SemkpError, match="expected one of argmax, refined, shape, auto"):
        resolve_method("nearest", dec)
    with pytest.raises(SemkpError, match="without its model and settings"):
        ShapeDecoder.from_meta({"model": {}})
    with pytest.raises(SemkpError, match="weight = -1"):
        DecoderSettings(weight=-1).check()


def test_keypoint_error_metric_decodes_with_the_shape_model(model):
    heat, pts, _ = cloud_with_heat()
    metric = KeypointError(6, method="shape")
    metric.decoder = ShapeDecoder(model, DecoderSettings(weight=1.0))
    metric.update(heat[None], pts[None], torch.tensor(COW[None], dtype=torch.float32))
    assert float(metric.compute()["kp_rmse"]) < 2.0  # cm; refined takes the decoy: ~12 cm
    ref = KeypointError(6, method="refined")
    ref.update(heat[None], pts[None], torch.tensor(COW[None], dtype=torch.float32))
    assert float(ref.compute()["kp_rmse"]) > 10.0


def test_annotation_folder_skips_bad_files_with_a_line(tmp_path):
    ann = tmp_path / "annotations"
    ann.mkdir()
    for i, X in enumerate(herd(4)):
        np.savetxt(ann / f"a{i}.csv", X, delimiter=",")
    (ann / "bad.csv").write_text("1,2\n")
    lines = []
    K = read_annotation_folder(tmp_path, 6, lines.append)
    assert K.shape == (4, 6, 3)
    assert len(lines) == 1 and "bad.csv" in lines[0] and "row 1 has 2 values" in lines[0]
    with pytest.raises(SemkpError, match="annotation folder not found"):
        read_annotation_folder(tmp_path / "nope", 6)


def test_a_folders_annotations_of_the_validation_scans_are_left_out():
    """A folder holding the whole training cohort holds the validation scans' annotations:
    those (equal within 1e-6 m) are left out of the shape model's fit, the rest kept in
    order; a folder of only those is refused."""
    from semkp.shape.fit import without_held_out
    H = herd(5)
    val = H[[1, 3]] + 1e-9                                  # the same annotations, read back
    kept, n = without_held_out(H, val)
    assert n == 2 and np.array_equal(kept, H[[0, 2, 4]])
    kept, n = without_held_out(H, H[:1] + 1e-3)             # 1 mm off: another animal
    assert n == 0 and np.array_equal(kept, H)
    assert without_held_out(H, H[:0])[1] == 0
    with pytest.raises(SemkpError, match="every annotation of the folder is one of the validation scans'"):
        without_held_out(H[[1, 3]], val)


# ----------------------------------------------------------------------------- checkpoints
def test_training_stores_a_decoder_that_predict_uses(tmp_path, tiny_ckpt):
    from semkp.inference import load_model, read_checkpoint
    from semkp.inference.predict import predict_path
    fit = read_checkpoint(tiny_ckpt["ckpt"])["hyper_parameters"]["meta"]["shape_decoder_fit"]
    from semkp.shape.fit import MISSING_HEATS, WEIGHTS
    assert fit["n_val_scans"] >= 1 and len(fit["val_rmse_cm"]) == len(WEIGHTS) * len(MISSING_HEATS)
    assert fit["weight"] == 0.1 and fit["mirror"] is True  # fitted on the heats inference decodes
    assert "test/shape/kp_rmse" in tiny_ckpt["metrics"]
    p = load_model(tiny_ckpt["ckpt"])
    assert p.decoder is not None and p.method_of("auto") == "shape"
    s = predict_path(tiny_ckpt["ckpt"], tiny_ckpt["root"] / "test", tmp_path, progress=False,
                     log=lambda s: None, png=False)
    assert s.done == 4
    info = json.loads(next(tmp_path.glob("*.json")).read_text())
    assert info["method"] == "shape" and info["plausibility"] >= 0
    assert all(isinstance(k["placed"], bool) for k in info["keypoints"])
    # the joint refinement's variance chosen on validation, with the build widening (defaults)
    from semkp.shape.fit import BUILD_SIGMA, SHAPE_REFINE_GRID
    assert len(fit["val_rmse_cm_by_shape_refine"]) == len(SHAPE_REFINE_GRID)
    assert fit["build_sigma"] == BUILD_SIGMA and p.decoder.model.build_sigma == BUILD_SIGMA
    assert info["shape_refine_m2"] == fit["shape_refine"] == p.decoder.settings.shape_refine
    assert info["heat_fit_m"] == fit["heat_fit"] == p.decoder.settings.heat_fit
    assert info["heat_fit_peak"] == ("local" if info["heat_fit_m"] else None)   # the default peak
    assert info["heat_fit_share"] is None   # only with the peak "blend"
    # the rig's camera table, from the same validation scans (every point has its camera's id)
    assert p.decoder.settings.camera_ids == fit["camera_ids"] and len(fit["camera_ids"]) >= 2
    assert p.missing_cameras is True and set(info["missing_cameras"]) <= set(fit["camera_ids"])
    from semkp import io
    raw = io.read_ply(next((tiny_ckpt["root"] / "test" / io.CLOUDS).glob("*.ply")))
    gone = int(np.bincount(raw["camera"]).argmax())          # the camera holding the most points
    keep = raw["camera"] != gone
    r = p.predict(raw["points"][keep], camera=raw["camera"][keep])
    assert gone in r["missing_cameras"] and r["method"] == "shape"
    off = load_model(tiny_ckpt["ckpt"])
    off.set_missing_cameras(False)
    r_off = off.predict(raw["points"][keep], camera=raw["camera"][keep])
    assert r_off["missing_cameras"] is None
    loss = p.decoder.settings.read_cameras(raw["camera"][keep])[1]   # what the reading acts on
    assert loss is not None and loss.max() > 0 and np.all(loss <= 1 + 1e-9)
    assert p.predict(raw["points"][keep])["missing_cameras"] is None  # no ids given: nothing read
    q = load_model(tiny_ckpt["ckpt"])
    q.decoder.settings = replace(q.decoder.settings, heat_fit=0.2, heat_fit_peak="blend", heat_fit_share=0.25)
    assert (q.heat_fit_peak, q.heat_fit_share) == ("blend", 0.25)
    q.decoder.settings = replace(q.decoder.settings, heat_fit=0.0)
    assert (q.heat_fit_peak, q.heat_fit_share) == (None, None)   # the fit off: nothing read
    # shape_refine= over the stored value: the same heat, the keypoints moved together
    other_tau = 0.005 if fit["shape_refine"] < 0.005 else 0.001
    refined_out = tmp_path / "refine"
    predict_path(tiny_ckpt["ckpt"], tiny_ckpt["root"] / "test", refined_out, progress=False,
                 log=lambda s: None, png=False, shape_refine=other_tau)
    name = next(tmp_path.glob("*.json")).name
    other = json.loads((refined_out / name).read_text())
    assert other["shape_refine_m2"] == other_tau and other["plausibility"] == info["plausibility"]
    moved = [np.linalg.norm(np.subtract(a["position"], b["position"]))
             for a, b in zip(info["keypoints"], other["keypoints"])]
    assert max(moved) > 1e-4
    with pytest.raises(SemkpError, match=r"shape_refine = -1.0, expected >= 0"):
        predict_path(tiny_ckpt["ckpt"], tiny_ckpt["root"] / "test", tmp_path / "bad", progress=False,
                     log=lambda s: None, png=False, shape_refine=-1)
    assert not (tmp_path / "bad").exists()  # refused before any scan
    p.decoder = None
    with pytest.raises(SemkpError, match="has no shape decoder"):
        p.set_shape_refine(0.001)


def test_shape_cli_refits_a_checkpoint_and_refuses_the_bundle(tmp_path, tiny_ckpt):
    import shutil
    ck = tmp_path / "copy.ckpt"
    shutil.copy(tiny_ckpt["ckpt"], ck)
    base = [sys.executable, "-m", "semkp.shape", "synthetic@data.source.generator=tiny",
            f"data.source.cache_dir={tiny_ckpt['cache']}", "data.num_workers=0"]
    r = subprocess.run(base + [f"ckpt={ck}", "build_sigma=0.7"], capture_output=True, text=True)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1
    assert "build_sigma = 0.7: expected a number in [0, 0.5)" in r.stderr
    r = subprocess.run(base + [f"ckpt={ck}", "fit_peak=top"], capture_output=True, text=True)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1
    assert "heat_fit_peak = 'top', expected one of local, free, hole" in r.stderr
    r = subprocess.run(base + [f"ckpt={ck}", "weight=-1"], capture_output=True, text=True)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1
    assert "weight = -1: expected a number >= 0" in r.stderr
    r = subprocess.run(base + [f"ckpt={ck}", "refine_after_fit=false", "refine_hit_first=true"],
                       capture_output=True, text=True)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1
    assert "refine_hit_first=true needs refine_after_fit=true" in r.stderr
    r = subprocess.run(base + [f"ckpt={ck}", "floor=0.02", "refine=true", "fit=true", "build_sigma=0.05",
                               "weight=0.3"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "shape decoder: fitted on" in r.stdout
    from semkp.inference import read_checkpoint
    from semkp.shape.fit import MISSING_HEATS, SHAPE_REFINE_GRID
    meta = read_checkpoint(ck)["hyper_parameters"]["meta"]
    assert meta["shape_decoder_fit"]["floor"] == 0.02
    # the defaults (conf/shape.yaml): tau chosen again after the fit, the hit keypoints keeping the first
    assert meta["shape_decoder_fit"]["refine_after_fit"] and meta["shape_decoder_fit"]["refine_hit_first"]
    assert meta["shape_decoder"]["settings"]["weight"] == meta["shape_decoder_fit"]["weight"] == 0.3
    assert list(meta["shape_decoder_fit"]["val_rmse_cm"]) == [f"w=0.3,missing={m:g}" for m in MISSING_HEATS]
    assert meta["shape_decoder"]["model"]["build_sigma"] == meta["shape_decoder_fit"]["build_sigma"] == 0.05
    # refine=true: the joint refinement's variance chosen on validation too, and stored
    by_tau = meta["shape_decoder_fit"]["val_rmse_cm_by_shape_refine"]
    assert len(by_tau) == len(SHAPE_REFINE_GRID)
    assert meta["shape_decoder"]["settings"]["shape_refine"] == meta["shape_decoder_fit"]["shape_refine"]
    # fit=true: the heat fit's radius with it
    from semkp.shape.fit import HEAT_FIT_GRID
    assert len(meta["shape_decoder_fit"]["val_rmse_cm_by_heat_fit"]) == len(HEAT_FIT_GRID)
    assert meta["shape_decoder"]["settings"]["heat_fit"] == meta["shape_decoder_fit"]["heat_fit"]
    assert meta["shape_decoder"]["settings"]["heat_fit_peak"] == meta["shape_decoder_fit"]["heat_fit_peak"] == "local"
    # annotations= the training cohort's own folder: its validation scans' annotations are left out
    from semkp.synthetic import load_preset
    cohort = Path(tiny_ckpt["cache"]) / load_preset("tiny").digest() / "train"
    r = subprocess.run(base + [f"ckpt={ck}", f"annotations={cohort}", "refine=false", "fit=false"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    n_ann = len(list((cohort / "annotations").glob("*.csv")))
    n_val = read_checkpoint(ck)["hyper_parameters"]["meta"]["shape_decoder_fit"]["n_val_scans"]
    assert f"left out {n_val} annotations of {cohort}" in r.stderr and n_val >= 1
    assert read_checkpoint(ck)["hyper_parameters"]["meta"]["shape_decoder_fit"]["n_fit"] == n_ann - n_val
    r = subprocess.run(base + ["ckpt=pretrained"], capture_output=True, text=True)
    assert r.returncode == 1 and "bundle=true" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run(base + [f"ckpt={tmp_path / 'none.ckpt'}"], capture_output=True, text=True)
    assert r.returncode == 1 and "checkpoint not found" in r.stderr


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory):
    sys.path.insert(0, str(Path(__file__).parent))
    from test_predict import make_tiny_checkpoint
    return make_tiny_checkpoint(tmp_path_factory)


def test_training_fits_the_decoder_with_the_heat_fit_peak_it_is_given(tmp_path, tiny_ckpt):
    """model.shape_fit_peak=blend: the decoder fitted after training reads the heats that
    way (and chooses its share wherever it chose a radius); a peak it does not know is
    refused when the model is built, before any epoch."""
    from hydra import compose, initialize_config_dir
    from semkp.cli import CONF_DIR
    from semkp.inference import read_checkpoint
    from semkp.train import train
    from tests.test_predict import TINY_TRAIN

    def cfg(out, peak, *more):
        with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
            return compose("train", overrides=[*TINY_TRAIN, f"data.source.cache_dir={tiny_ckpt['cache']}",
                                               f"paths.output_dir={out}", f"model.shape_fit_peak={peak}",
                                               "trainer.max_epochs=1", *more])
    train(cfg(tmp_path / "blend", "blend"))
    best = sorted((tmp_path / "blend" / "checkpoints").glob("epoch_*.ckpt"))[0]
    meta = read_checkpoint(best)["hyper_parameters"]["meta"]
    settings, fit = meta["shape_decoder"]["settings"], meta["shape_decoder_fit"]
    assert settings["heat_fit_peak"] == fit["heat_fit_peak"] == "blend"
    if settings["heat_fit"] > 0:
        assert settings["heat_fit_share"] == fit["heat_fit_share"] and len(fit["val_rmse_cm_by_share"]) == 5
    else:
        assert "val_rmse_cm_by_share" not in fit
    with pytest.raises(SemkpError, match=r"model.shape_fit_peak = 'top', expected one of local, free, hole, blend"):
        train(cfg(tmp_path / "bad", "top"))
    assert not list((tmp_path / "bad").glob("checkpoints/*.ckpt"))
    with pytest.raises(SemkpError, match=r"model.shape_refine_hit_first=true needs model.shape_refine_after_fit=true"):
        train(cfg(tmp_path / "bad_hit", "local", "model.shape_refine_after_fit=false", "model.shape_refine_hit_first=true"))
    assert not list((tmp_path / "bad_hit").glob("checkpoints/*.ckpt"))
