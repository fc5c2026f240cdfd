"""semkp.transfer: each factor's generator edit, the posture centres it relies on, and the
whole benchmark on the tiny preset with the session's tiny checkpoint."""
from __future__ import annotations

import copy
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from semkp.errors import SemkpError
from semkp.synthetic.config import load_preset, parse_config
from semkp.synthetic.params import sample_animal
from semkp.transfer.collections import BY_NAME, FACTORS, REFERENCE, collection_config, pick
from semkp.transfer.paired import paired_difference, tally
from semkp.transfer.run import _load_raw, main, parse_args, rerender, run


@pytest.fixture(scope="module")
def base():
    return load_preset("default").to_dict()


def _config(name, base, n=3):
    return collection_config(BY_NAME[name], base, lambda p: load_preset(p).to_dict(), n)


def test_each_factor_moves_its_own_part_of_the_config_only(base):
    for f in FACTORS:
        g = _config(f.name, base)
        parse_config(g)  # every collection is a valid generator config
        assert g["cohorts"] == {"test": 3}
        if f.preset:
            continue
        changed = {(s, k) for s in g if isinstance(g[s], dict) and s != "cohorts"
                   for k in g[s] if g[s][k] != base[s].get(k)}
        assert (not changed) == (f.name == REFERENCE), (f.name, changed)
    hip = _config("hip_height_up", base)["animal"]["hip_height"]
    np.testing.assert_allclose(hip, np.array(base["animal"]["hip_height"]) * 1.1)
    lo, hi = _config("crop_more", base)["rig"]["box_y"]
    assert (lo, hi) == pytest.approx((base["rig"]["box_y"][0] - 0.15, base["rig"]["box_y"][1] + 0.15))
    assert _config("lower_rows_down", base)["rig"]["lower_z"] == pytest.approx(base["rig"]["lower_z"] - 0.05)
    assert _config("noise_x2", base)["sensor"]["subpixel"] == pytest.approx(2 * base["sensor"]["subpixel"])


def test_the_long_stride_is_one_walk_beyond_the_training_swing(base):
    from semkp.synthetic.collection import draw_collection
    g = parse_config(_config("stride_long", base))
    d = parse_config(base)
    amp = 1.2 * d.posture.leg_swing
    assert g.posture.leg_swing == pytest.approx(amp) and g.posture.gait_coupling == 1.0
    for i in range(40):
        a = sample_animal(np.random.default_rng(i), g.animal, g.posture)
        swing = np.abs(a.leg_swing)
        # A sin and A cos of the stride's moment, each on two legs: the larger pair lies
        # at A / sqrt 2 or beyond, and none past A
        assert np.sort(swing)[-2] >= amp / np.sqrt(2) - 1e-9 and swing.max() <= amp + 1e-9
        # the fore legs swing in antiphase, as do the hind legs (semkp.synthetic.params)
        fore, hind = np.array(a.leg_swing)[[1, 2]], np.array(a.leg_swing)[[0, 3]]
        assert fore.sum() == pytest.approx(0.0, abs=1e-9) and hind.sum() == pytest.approx(0.0, abs=1e-9)
        # the same body as the reference's animal
        assert a.hip_height == sample_animal(np.random.default_rng(i), d.animal, d.posture).hip_height
    # the test collection's posture jitter scales both alike: the numbers the factor's
    # line states (25.0 against the in-distribution 20.9 and the training 18.2 deg)
    stride = draw_collection(g, "test").posture.leg_swing
    assert stride == pytest.approx(25.0, abs=0.05) and stride / np.sqrt(2) == pytest.approx(17.7, abs=0.05)
    assert draw_collection(d, "test").posture.leg_swing == pytest.approx(20.9, abs=0.05)
    assert draw_collection(d, "train").posture.leg_swing == pytest.approx(18.2, abs=0.05)


def test_a_compound_factor_is_its_parts_applied_in_turn(base):
    from semkp.transfer.collections import HERD, POSTURE, RIG
    g = _config("compound_all", base)
    parts = copy.deepcopy(base)
    for name in HERD + RIG + POSTURE + ("stride_long",):
        BY_NAME[name].edit(parts)
    parts["cohorts"] = {"test": 3}
    assert g == parts
    # the compound moved everything each of its parts moves, as that part moves it
    for name in HERD + RIG + POSTURE:
        one = _config(name, base)
        for section in ("animal", "posture", "rig", "sensor", "collection"):
            for key, v in one[section].items():
                if v != base[section].get(key):
                    assert g[section][key] == v, (name, section, key)
    assert {f.group for f in FACTORS if f.name.startswith("compound_")} == {"compound"}


def test_posture_centres_shift_the_draws_and_leave_the_default_digest(base):
    g = parse_config(_config("head_raised", base))
    pitches = [sample_animal(np.random.default_rng(i), g.animal, g.posture).neck_pitch for i in range(50)]
    assert min(pitches) >= 30.0 - 1e-9 and max(pitches) <= 40.0 + 1e-9
    # the same draws as the default, shifted: the generator stays paired animal by animal
    d = parse_config(base)
    a = sample_animal(np.random.default_rng(7), d.animal, d.posture)
    b = sample_animal(np.random.default_rng(7), d.animal, parse_config(_config("yaw_10", base)).posture)
    assert b.hip_height == a.hip_height
    # a centre at 0 is not in the digest: configs without centres keep their caches
    assert "yaw_center" not in d.to_dict()["posture"]
    assert parse_config({**base, "posture": {**base["posture"], "yaw_center": 0.0}}).digest() == d.digest()
    assert parse_config({**base, "posture": {**base["posture"], "yaw_center": 5.0}}).digest() != d.digest()


def test_bad_arguments_get_one_line():
    with pytest.raises(SemkpError, match="unknown factor nope"):
        pick("hip_height_up,nope")
    assert [f.name for f in pick("far_side")] == [REFERENCE, "far_side"]
    with pytest.raises(SemkpError, match="not key=value"):
        parse_args(["ckpt"])
    with pytest.raises(SemkpError, match="unknown argument colour"):
        parse_args(["colour=red"])
    assert parse_args(["ckpt=a", "ckpt=b", "scans=3"]) == {"ckpt": ["a", "b"], "label": [], "scans": "3"}
    assert main(["scans=3"]) == 1  # no checkpoint: one line, exit 1


def test_the_benchmark_on_the_tiny_preset(tiny_ckpt, tmp_path):
    res = run([str(tiny_ckpt["ckpt"])], ["tiny"], "hip_height_up,far_side", n=2, preset="tiny",
              out=tmp_path, cache_dir=tiny_ckpt["cache"], log=lambda s: None)
    per = res["scores"]["tiny"]
    assert list(per) == [REFERENCE, "hip_height_up", "far_side"]
    assert set(per[REFERENCE]) == {"argmax", "refined", "shape"}  # the tiny model has a decoder
    for method, s in per[REFERENCE].items():
        assert s["ratio"] == pytest.approx(1.0)
        assert 0.0 <= s["far_share"] <= 1.0 and len(s["per_keypoint_cm"]) == 6
    for f in ("transfer.json", "transfer.md", "transfer.png", "raw/tiny.npz"):
        assert (tmp_path / f).is_file()
    assert json.loads((tmp_path / "transfer.json").read_text())["scans_per_collection"] == 2
    md = (tmp_path / "transfer.md").read_text()
    assert "| far_side |" in md and "shape RMSE cm" in md
    # a second run reads the scores back instead of scoring again
    again = run([str(tiny_ckpt["ckpt"])], ["tiny"], "hip_height_up,far_side", n=2, preset="tiny",
                out=tmp_path, cache_dir=tiny_ckpt["cache"], log=lambda s: None)
    assert json.dumps(again["scores"], default=float) == json.dumps(res["scores"], default=float)
    flags = res["union_flags"]["tiny"]
    assert {"auroc_plausibility", "auroc_shape_d2", "auroc_peak_heat"} <= set(flags)
    assert res["union_flags_8cm"]["tiny"]["limit_cm"] == 8.0
    chosen = pick("hip_height_up,far_side")
    stored = str(np.load(tmp_path / "raw/tiny.npz")["__key__"])
    assert json.loads(stored)["checkpoint_sha256"] and set(json.loads(stored)["collections"]) == {
        REFERENCE, "hip_height_up", "far_side"}
    assert _load_raw(tmp_path / "raw/tiny.npz", chosen, stored) is not None
    # another checkpoint under the same label, or a collection whose preset moved: scored again
    moved = json.dumps({**json.loads(stored), "checkpoint_sha256": "0" * 64}, sort_keys=True)
    assert _load_raw(tmp_path / "raw/tiny.npz", chosen, moved) is None
    # ... and so are scores of an earlier decoder (one that decodes the same heat otherwise)
    from semkp.shape.decode import DECODER_VERSION
    assert json.loads(stored)["decoder_version"] == DECODER_VERSION
    older = json.dumps({**json.loads(stored), "decoder_version": DECODER_VERSION - 1}, sort_keys=True)
    assert _load_raw(tmp_path / "raw/tiny.npz", chosen, older) is None
    # shape_refine= decodes the same heats otherwise: its own key, scored again, and said
    from semkp.inference import load_model
    stored_tau = load_model(tiny_ckpt["ckpt"]).decoder.settings.shape_refine
    assert json.loads(stored).get("shape_refine", 0.0) == stored_tau  # absent when 0
    tau = 0.005 if stored_tau < 0.005 else 0.001
    refined_run = run([str(tiny_ckpt["ckpt"])], ["tiny"], "hip_height_up,far_side", n=2, preset="tiny",
                      out=tmp_path / "refine", cache_dir=tiny_ckpt["cache"], log=lambda s: None,
                      shape_refine=tau)
    assert json.loads(str(np.load(tmp_path / "refine/raw/tiny.npz")["__key__"]))["shape_refine"] == tau
    assert refined_run["checkpoints"][0]["shape_refine_m2"] == tau
    assert f"decoded with shape_refine {tau:g} m^2" in (tmp_path / "refine/transfer.md").read_text()
    assert (refined_run["scores"]["tiny"][REFERENCE]["refined"] == per[REFERENCE]["refined"])
    assert refined_run["scores"]["tiny"][REFERENCE]["shape"]["rmse_cm"] != per[REFERENCE]["shape"]["rmse_cm"]
    # heat_fit= likewise: its own key (absent when off), said in the report
    stored_fit = load_model(tiny_ckpt["ckpt"]).decoder.settings.heat_fit
    assert json.loads(stored).get("heat_fit", 0.0) == stored_fit
    radius = 0.0 if stored_fit else 0.2
    fit_run = run([str(tiny_ckpt["ckpt"])], ["tiny"], "hip_height_up", n=2, preset="tiny",
                  out=tmp_path / "fit", cache_dir=tiny_ckpt["cache"], log=lambda s: None, heat_fit=radius)
    assert json.loads(str(np.load(tmp_path / "fit/raw/tiny.npz")["__key__"])).get("heat_fit", 0.0) == radius
    assert fit_run["checkpoints"][0]["heat_fit_m"] == radius
    assert f"decoded with heat_fit {radius:g} m" in (tmp_path / "fit/transfer.md").read_text()
    # the decoder against refined, paired over the same scans, in the json and the report
    vs = per["far_side"]["shape"]["vs_refined"]
    assert vs["low_cm"] <= vs["diff_cm"] <= vs["high_cm"]
    assert vs["diff_cm"] == pytest.approx(per["far_side"]["shape"]["rmse_cm"]
                                          - per["far_side"]["refined"]["rmse_cm"])
    t = res["decoder_vs_refined"]["tiny"]
    assert t["better"] + t["worse"] + t["unresolved"] == 2  # the two collections beside the reference
    assert "## The shape decoder against refined, paired" in md
    # the report re-rendered from transfer.json and raw/ alone gives the same numbers
    (tmp_path / "transfer.md").unlink()
    again = rerender(tmp_path, log=lambda s: None)
    assert json.dumps(again["scores"], default=float) == json.dumps(res["scores"], default=float)
    assert (tmp_path / "transfer.md").read_text() == md
    with pytest.raises(SemkpError, match="no transfer.json to re-render"):
        rerender(tmp_path / "nowhere")
    assert main([f"report={tmp_path}", "ckpt=x"]) == 1   # report= takes no other argument
    # raw scores from before the plausibility was the decoder's energy (no shape_d2, no
    # key) are scored again, not read back as energies
    z = dict(np.load(tmp_path / "raw/tiny.npz"))
    old = {k: v for k, v in z.items() if not k.endswith("__shape_d2") and k != "__key__"}
    np.savez_compressed(tmp_path / "raw/tiny.npz", **old)
    assert _load_raw(tmp_path / "raw/tiny.npz", chosen, stored) is None


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory):
    sys.path.insert(0, str(Path(__file__).parent))
    from test_predict import make_tiny_checkpoint
    return make_tiny_checkpoint(tmp_path_factory)


def test_a_paired_difference_by_hand():
    a = np.linspace(1.0, 8.0, 24 * 6).reshape(24, 6)
    same = paired_difference(a, a.copy())
    assert same == {"diff_cm": 0.0, "low_cm": 0.0, "high_cm": 0.0, "verdict": "unresolved"}
    # halving every error halves the RMSE of every resample: better, the interval inside
    # minus half the RMSE of the best and the worst scan
    half = paired_difference(a, a / 2)
    rmse = np.sqrt(np.mean(a ** 2))
    assert half["diff_cm"] == pytest.approx(-rmse / 2) and half["verdict"] == "better"
    scan = np.sqrt(np.mean(a ** 2, axis=1))
    assert -scan.max() / 2 <= half["low_cm"] <= half["high_cm"] <= -scan.min() / 2
    assert paired_difference(a / 2, a)["verdict"] == "worse"
    # one scan of 24 better, the rest equal: a third of the resamples leave it out
    # ((23/24)^24 = 0.36), so the interval reaches 0 and the collection cannot tell
    ones = np.ones((24, 6))
    one = ones.copy()
    one[0] = 0.0
    d = paired_difference(ones, one)
    assert d["diff_cm"] == pytest.approx(np.sqrt(23 / 24) - 1) and d["high_cm"] == 0.0
    assert d["verdict"] == "unresolved"
    t = tally([half, same, d])
    assert (t["better"], t["worse"], t["unresolved"], t["lower_point_estimate"]) == (1, 0, 2, 2)
    assert t["mean_diff_cm"] == pytest.approx((half["diff_cm"] + d["diff_cm"]) / 3)
    with pytest.raises(SemkpError, match=r"one shape, got \(24, 6\) and \(23, 6\)"):
        paired_difference(a, a[1:])
    with pytest.raises(SemkpError, match="level=1.5"):
        paired_difference(a, a, level=1.5)


def test_a_scan_interval_leaves_out_resamples_without_a_value():
    from semkp.inference.bootstrap import scan_interval
    # the mean of one scan in four: 1 where the resample holds it, else 0/0 (left out)
    value = np.array([1.0, 0.0, 0.0, 0.0])
    hit = np.array([1.0, 0.0, 0.0, 0.0])
    mean_over_hits = lambda idx: value[idx].sum(-1) / hit[idx].sum(-1)
    assert scan_interval(mean_over_hits, 4) == (1.0, 1.0)
    low, high = scan_interval(lambda idx: np.full(len(idx), np.nan), 4)
    assert np.isnan(low) and np.isnan(high)
    # the share of a resample's 40 draws that are scan 0: binomial (40, 1/40) / 40, whose
    # 2.5th and 97.5th percentiles are 0 and 3 draws (P(<= 2) = 0.92, P(<= 3) = 0.98)
    assert scan_interval(lambda idx: (idx == 0).mean(-1), 40, n_boot=4000) == (0.0, pytest.approx(3 / 40))
