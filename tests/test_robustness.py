"""semkp.inference.uncertainty, semkp.inference.tta and semkp.robustness: numbers by hand, then the commands on
the session's tiny checkpoints (test_predict.make_tiny_checkpoint: best and last of one
2-epoch run are the two checkpoints)."""
from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from semkp import io
from semkp.cli import CONF_DIR
from semkp.inference import load_model
from semkp.inference.predict import predict_path
from semkp.robustness import Record, cli_arguments, main, summarize
from semkp.scan import CATTLE
from semkp.inference.tta import predict_views
from semkp.inference.uncertainty import auroc, keypoint_spread, low_confidence_threshold
from tests.conftest import TINY_DATA, TINY_PN2
from test_predict import make_tiny_checkpoint  # noqa: F401  (the shared session checkpoint)

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    return make_tiny_checkpoint(tmp_path_factory)


def _cfg(tiny, *overrides):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose("robustness", overrides=[
            "synthetic@data.source.generator=tiny", f"data.source.cache_dir={tiny['cache']}",
            "data.num_workers=0", "progress=false", *overrides])


# ----------------------------------------------------------------------------- by hand
def test_auroc_by_hand():
    # every positive above every negative: 1; reversed: 0
    assert auroc([0.9, 0.8, 0.3, 0.6, 0.2], [1, 1, 0, 0, 0]) == 1.0
    assert auroc([0.1, 0.2, 0.9], [1, 1, 0]) == 0.0
    # pos {0.5, 0.7}, neg {0.5, 0.2}: pairs (0.5, 0.5) a tie = 1/2, the other three won
    assert auroc([0.5, 0.7, 0.5, 0.2], [1, 1, 0, 0]) == pytest.approx(3.5 / 4)
    assert math.isnan(auroc([0.1, 0.2], [0, 0])) and math.isnan(auroc([0.3], [1]))


def test_threshold_rule_by_hand():
    bad = np.linspace(0.1, 1.0, 10)            # 10 keypoints with error > 10 cm
    good = np.array([0.3, 0.92, 0.99, 0.5])    # 4 with errors <= 10 cm
    conf = np.r_[bad, good]
    err = np.r_[np.full(10, 25.0), [1.0, 5.0, 10.0, 9.0]]  # 10.0 is not "> 10"
    r = low_confidence_threshold(conf, err)
    # k = ceil(0.9 * 10) = 9: between c_(9) = 0.9 and c_(10) = 1.0
    assert r["threshold"] == pytest.approx(0.95)
    assert r["recall_achieved"] == 0.9 and r["n_bad"] == 10 and r["n_keypoints"] == 14
    assert r["false_flag_rate"] == pytest.approx(3 / 4)   # 0.3, 0.92, 0.5 < 0.95
    # ties with c_(k) must fall below the cut too
    tied = low_confidence_threshold(np.r_[np.full(9, 0.2), 0.5], np.full(10, 20.0))
    assert tied["threshold"] == pytest.approx(0.35) and tied["recall_achieved"] == 0.9
    top = low_confidence_threshold(np.full(4, 0.4), np.full(4, 30.0))
    assert top["threshold"] == pytest.approx(0.4 + 1e-6) and top["recall_achieved"] == 1.0
    assert top["false_flag_rate"] is None
    none = low_confidence_threshold([0.2, 0.9], [3.0, 4.0])
    assert none["threshold"] is None and none["n_bad"] == 0


def test_keypoint_spread_by_hand():
    views = np.zeros((2, 2, 3))
    views[1, 0] = [0.02, 0, 0]            # keypoint 0 at 0 and 2 cm: 1 cm from the mean
    views[:, 1] = [[1, 1, 1], [1, 1, 1]]  # keypoint 1 the same twice
    np.testing.assert_allclose(keypoint_spread(views), [0.01, 0.0])
    np.testing.assert_array_equal(keypoint_spread(views[:1]), [0.0, 0.0])


def test_summary_rows_by_hand():
    m = 6
    e = lambda *v: np.array(v, float)
    clean = Record("clean", "-", 0, "s", "", e(1, 2, 3, 4, 5, 6), e(.9, .9, .9, .9, .9, .9), np.zeros(m, bool))
    f1 = Record("kick", "1 deg, 1 cm", 1, "s", "camera 3", e(20, 2, 3, 4, 5, 6),
                e(.5, .9, .9, .9, .9, .9), np.array([1, 1, 0, 0, 0, 0], bool))
    rows = summarize([clean, f1], threshold=0.6, pck_cm=(2, 5, 10))
    assert [(r["fault"], r["severity"]) for r in rows] == [("clean", "-"), ("kick", "1 deg, 1 cm")]
    k = rows[1]
    assert k["inputs"] == 1 and k["affected"] == 2 and k["keypoints"] == 6
    assert k["rmse_all_cm"] == pytest.approx(math.sqrt((400 + 4 + 9 + 16 + 25 + 36) / 6))
    assert k["rmse_affected_cm"] == pytest.approx(math.sqrt((400 + 4) / 2))
    assert k["rmse_affected_clean_cm"] == pytest.approx(math.sqrt((1 + 4) / 2))
    assert k["heat_affected"] == pytest.approx(0.7) and k["heat_affected_clean"] == pytest.approx(0.9)
    assert k["flagged_affected"] == 0.5 and k["pck10"] == pytest.approx(5 / 6)
    assert k["auroc"] == 1.0  # the one bad keypoint has the lowest heat
    assert math.isnan(rows[0]["rmse_affected_cm"]) and math.isnan(rows[0]["auroc"])
    # one scan: every resample is that scan, so the interval is the ratio itself
    assert k["ratio_affected"] == pytest.approx(k["rmse_affected_cm"] / k["rmse_affected_clean_cm"])
    assert k["ratio_affected_low"] == pytest.approx(k["ratio_affected"]) == k["ratio_affected_high"]
    assert "ratio_affected" not in rows[0]   # clean: nothing affected


def test_the_plausibility_of_faulted_inputs_against_clean_by_hand():
    from semkp.robustness.metrics import input_flags
    z = np.zeros(6, bool)
    rec = lambda fault, scan, err, pl: Record(fault, "-" if fault == "clean" else "1", 0 if fault == "clean" else 1,
                                             scan, "", np.full(6, float(err)), np.full(6, 0.8), z, plausibility=pl)
    rs = [rec("clean", "a", 1, 1.0), rec("clean", "b", 2, 2.0),
          rec("row", "a", 12, 4.0), rec("row", "b", 3, 1.5)]
    rows = summarize(rs, threshold=0.6)
    assert rows[0]["plausibility_mean"] == 1.5 and "auroc_plausibility_vs_clean" not in rows[0]
    # faulted 4.0 and 1.5 against clean 1.0 and 2.0: 3 of the 4 pairs ordered right
    assert rows[1]["plausibility_mean"] == 2.75 and rows[1]["auroc_plausibility_vs_clean"] == 0.75
    f = input_flags(rs)
    assert (f["n_scans"], f["n_bad"]) == (4, 1) and f["auroc_plausibility"] == 1.0  # 12 cm, most implausible
    assert f["bad_by_fault"] == {"row 1": 1}                                # the one bad input's fault
    assert math.isnan(f["auroc_peak_heat"]) or f["auroc_peak_heat"] == 0.5   # every heat 0.8: no order
    assert input_flags([rec("clean", "a", 1, None)]) is None                # no shape model


def test_the_occlusion_ratio_interval_resamples_scans():
    from semkp.robustness.metrics import goal_lines, ratio_interval
    one = np.array([1, 0, 0, 0, 0, 0], bool)
    clean, faulted = {}, []
    # scan s0 doubles its affected error, s1 triples it; clean errors 1 cm everywhere;
    # drop_keypoint gives a scan several inputs: s0 two, s1 one
    for name, k, inputs in (("s0", 2.0, 2), ("s1", 3.0, 1)):
        clean[name] = Record("clean", "-", 0, name, "", np.ones(6), np.ones(6), np.zeros(6, bool))
        for _ in range(inputs):
            faulted.append(Record("drop_keypoint", "2 cameras", 1, name, "", np.full(6, k), np.ones(6), one))
    r = ratio_interval(faulted, clean)
    # all inputs: sqrt((4 + 4 + 9) / 3) / 1; resamples of scans only: s0 alone 2, s1 alone 3
    assert r["ratio_affected"] == pytest.approx(math.sqrt(17 / 3))
    assert r["ratio_affected_low"] == pytest.approx(2.0) and r["ratio_affected_high"] == pytest.approx(3.0)
    rows = summarize(list(clean.values()) + faulted, threshold=0.6)
    line = goal_lines(rows)[0]
    assert "= 2.38 x clean" in line and "95 % interval 2.00-3.00 over scans" in line and "not met" in line


def test_cli_sugar_becomes_hydra_overrides():
    assert cli_arguments(["calibrate", "ckpt=a.ckpt"]) == ["mode=calibrate", "ckpt=a.ckpt"]
    assert cli_arguments(["ckpt=/x/a.ckpt", "seed=1", "ckpt=/y/it's.ckpt", "faults=kick,cut"]) == [
        "ckpt=['/x/a.ckpt','/y/it\\'s.ckpt']", "seed=1", "faults=[kick,cut]"]
    assert cli_arguments(["faults=[kick]", "faults_x=1"]) == ["faults=[kick]", "faults_x=1"]
    # label= repeats as semkp.transfer's does, in the order of the checkpoints
    assert cli_arguments(["ckpt=a", "label=recipe", "ckpt=b", "label=it's"]) == [
        "ckpt=['a','b']", "labels=['recipe','it\\'s']"]
    assert cli_arguments(["ckpt=a", "label=one"]) == ["ckpt=a", "labels=['one']"]


# ----------------------------------------------------------------------------- tta
def _scan(tiny, name="test_0000"):
    return io.read_npz(tiny["root"] / "test" / io.PREPROCESSED / f"{name}.npz")


def test_tta_1_is_the_single_pass_exactly(tiny, tmp_path):
    pred = load_model(tiny["ckpt"])
    pts = _scan(tiny).points
    one, single = predict_views(pred, pts, k=1), pred.predict(pts)
    for key in ("heat", "keypoints", "confidence", "peak"):
        assert np.array_equal(one[key], single[key]), key
    np.testing.assert_array_equal(one["spread"], np.zeros(6))
    inp = tiny["root"] / "test" / io.PREPROCESSED / "test_0000.npz"
    predict_path(tiny["ckpt"], inp, tmp_path / "a", progress=False, png=False, log=lambda s: None)
    predict_path(tiny["ckpt"], inp, tmp_path / "b", progress=False, png=False, tta=1, log=lambda s: None)
    for ext in ("csv", "json", "ply"):
        assert (tmp_path / "a" / f"test_0000.{ext}").read_bytes() == \
            (tmp_path / "b" / f"test_0000.{ext}").read_bytes(), ext
    # K views: view 0 is that single pass; the JSON gains each keypoint's spread
    three = predict_views(pred, pts, k=3, seed=0, name="test_0000")
    np.testing.assert_array_equal(three["views"][0], single["keypoints"])
    assert three["heat"].shape == single["heat"].shape and (three["spread"] >= 0).all()
    predict_path(tiny["ckpt"], inp, tmp_path / "c", progress=False, png=False, tta=3, log=lambda s: None)
    info = json.loads((tmp_path / "c" / "test_0000.json").read_text())
    assert info["tta"] == 3 and all("spread_cm" in k for k in info["keypoints"])
    again = predict_views(pred, pts, k=3, seed=0, name="test_0000")
    np.testing.assert_array_equal(again["heat"], three["heat"])  # seeded


class _KnowsLeftFromRight:
    """A fake model that is right on the original cloud: channel j peaks at the point
    nearest anchor_j, anchors placed by the cloud's mean x and the sign of the keypoint's
    side (right = -x). On a mirrored cloud it still calls +x left, so its channels come
    out swapped: tta must relabel them by the flip permutation."""

    def __init__(self, anchors_rel):
        self.anchors_rel = np.asarray(anchors_rel, np.float64)   # (m, 3) relative to mean x
        self.schema = CATTLE

    def predict(self, points, method="refined", radius=0.03, camera=None):
        p = np.asarray(points, np.float64)
        a = self.anchors_rel + [p[:, 0].mean(), 0, 0]
        d = np.linalg.norm(p[:, None] - a[None], axis=-1)          # (n, m)
        heat = np.exp(-(d / 0.05) ** 2).astype(np.float32)
        peak = heat.argmax(0)
        return {"heat": heat, "keypoints": p[peak].astype(np.float32),
                "confidence": heat.max(0), "peak": peak}

    def keypoints_of(self, heat, points, method="refined", radius=0.03, camera=None):
        """The averaged views' keypoints (semkp.inference.Predictor.keypoints_of): argmax."""
        peak = heat[0].argmax(0)
        return {"keypoints": points[0][peak].numpy(), "method": "argmax",
                "plausibility": None, "placed": np.zeros(heat.shape[-1], bool)}


def test_tta_mirrored_views_are_relabelled_by_the_flip_permutation():
    rng = np.random.default_rng(0)
    pts = rng.uniform([-0.4, -1, -0.2], [0.4, 1, 0.2], (4000, 3)).astype(np.float32)
    pts[:, 0] -= pts[:, 0].mean()
    # right legs at -x, left legs at +x (mirror images), hip and neck on the midline
    anchors = np.array([[-0.3, 0.8, 0], [-0.3, -0.8, 0], [0, 0.9, 0.1], [0, -0.9, 0.1],
                        [0.3, -0.8, 0], [0.3, 0.8, 0]])
    fake = _KnowsLeftFromRight(anchors)
    r = predict_views(fake, pts, k=4, mirror=True, seed=1, name="x", method="argmax")
    # each view's answer is the same keypoint, a few mm apart (subsets): never its twin
    # across the body (60 cm away), which an unrelabelled mirrored view would give
    assert r["spread"].max() < 0.02
    np.testing.assert_allclose(r["views"][1], r["views"][0], atol=0.03)  # view 1 is mirrored
    assert r["heat"].shape == (4000, 6) and r["heat"].max() <= 1.0


# ----------------------------------------------------------------------------- commands
def test_robustness_cli_with_two_checkpoints_writes_tables_and_plots(tiny, tmp_path):
    out = tmp_path / "rob"
    cmd = [sys.executable, "-m", "semkp.robustness", f"ckpt={tiny['ckpt']}", f"ckpt={tiny['last']}",
           "synthetic@data.source.generator=tiny", f"data.source.cache_dir={tiny['cache']}",
           "data.num_workers=0", f"out={out}", "progress=false"]
    r = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300,
                       env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    print(r.stdout)  # the table, for the record (pytest -s)
    names = {p.name for p in out.iterdir()}
    assert {"robustness.md", "robustness.json", "instances.csv"} <= names
    assert {f"fault_{f}.png" for f in ("drop_random", "drop_keypoint", "kick", "row",
                                       "recalibrated", "strays", "cut")} <= names
    res = json.loads((out / "robustness.json").read_text())
    assert res["n_scans"] == 4 and len(res["checkpoints"]) == 2
    for ck in res["checkpoints"]:
        keys = [(row["fault"], row["severity"]) for row in ck["rows"]]
        assert keys[0] == ("clean", "-") and len(keys) == 1 + 3 + 2 + 4 + 4 + 1 + 3 + 4
        assert ck["threshold"] == 0.6 and ck["threshold_source"] == "default"
        dk = next(row for row in ck["rows"] if row["fault"] == "drop_keypoint")
        assert dk["inputs"] == 4 * 6 and dk["affected"] == 4 * 6  # each keypoint occluded once
        for row in ck["rows"]:
            assert row["rmse_all_cm"] > 0 and 0 <= row["pck10"] <= 1
        # the tiny models carry a shape model: its energy per input, and as a flag
        assert all("plausibility_mean" in row for row in ck["rows"])
        assert ck["input_flags"]["n_scans"] == sum(row["inputs"] for row in ck["rows"])
        assert sum(ck["input_flags"]["bad_by_fault"].values()) == ck["input_flags"]["n_bad"]
        assert dk["ratio_affected_low"] <= dk["ratio_affected"] <= dk["ratio_affected_high"]
    md = (out / "robustness.md").read_text()
    assert "AUROC vs clean" in md and "Inputs with RMSE > 10 cm among the clean and faulted" in md
    assert md.count("| drop_keypoint | 2 cameras |") == 2 + 1  # two tables and the comparison
    assert "## Comparison" in md and "Goal (issue 13)" in md
    with open(out / "instances.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    n_inputs = sum(row["inputs"] for ck in res["checkpoints"] for row in ck["rows"])
    assert len(rows) == n_inputs * 6 and all(r["plausibility"] for r in rows)
    assert (out / "fault_kick.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "robustness: 4 scans, 2 checkpoint(s)" in r.stdout


def test_calibrate_stores_the_rule_s_threshold_and_predict_and_evaluate_use_it(tiny, tmp_path):
    ckpt = tmp_path / "model.ckpt"
    shutil.copy(tiny["last"], ckpt)
    before = torch.load(ckpt, weights_only=True)
    faults = "faults=[drop_keypoint,kick]"
    assert main(_cfg(tiny, "mode=calibrate", f"ckpt={ckpt}", faults)) == 0
    after = torch.load(ckpt, weights_only=True)
    meta = after["hyper_parameters"]["meta"]
    cal = meta["low_confidence_calibration"]
    assert cal["scans"] == "synthetic data, val set" and cal["faults"] == ["drop_keypoint", "kick"]
    # the same rule on the same inputs, scored by the evaluate mode on the validation set
    assert main(_cfg(tiny, f"ckpt={tiny['last']}", faults, "subset=val", f"out={tmp_path / 'v'}")) == 0
    with open(tmp_path / "v" / "instances.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    want = low_confidence_threshold([float(r["confidence"]) for r in rows],
                                    [float(r["error_cm"]) for r in rows])
    assert cal["n_inputs"] * 6 == len(rows) and cal["n_bad"] == want["n_bad"]
    assert meta["low_confidence"] == pytest.approx(want["threshold"], abs=1e-5)
    # the rest of the checkpoint is unchanged
    assert set(after) == set(before)
    for k, v in before["state_dict"].items():
        assert torch.equal(v, after["state_dict"][k])
    # predict and evaluate now flag with it by default; low_confidence= still wins
    inp = tiny["root"] / "test" / io.PREPROCESSED / "test_0000.npz"
    predict_path(ckpt, inp, tmp_path / "p", progress=False, png=False, log=lambda s: None)
    info = json.loads((tmp_path / "p" / "test_0000.json").read_text())
    assert info["low_confidence_threshold"] == pytest.approx(meta["low_confidence"])
    assert info["low_confidence_source"] == "checkpoint"
    for k in info["keypoints"]:
        assert k["low_confidence"] == (k["confidence"] < meta["low_confidence"])
    predict_path(ckpt, inp, tmp_path / "q", progress=False, png=False, low_confidence=0.3,
                 log=lambda s: None)
    q = json.loads((tmp_path / "q" / "test_0000.json").read_text())
    assert (q["low_confidence_threshold"], q["low_confidence_source"]) == (0.3, "override")
    from semkp.inference.evaluate import evaluate
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        ecfg = compose("evaluate", overrides=[
            "synthetic@data.source.generator=tiny", f"data.source.cache_dir={tiny['cache']}",
            "data.num_workers=0", f"ckpt={ckpt}", f"out={tmp_path / 'e'}", "progress=false",
            "n_render=0"])
    unc = evaluate(ecfg)["uncertainty"]
    assert unc["low_confidence_threshold"] == pytest.approx(meta["low_confidence"])
    assert unc["low_confidence_source"] == "checkpoint" and 0 <= unc["flagged_share"] <= 1
    # a checkpoint without a calibration keeps 0.6
    predict_path(tiny["last"], inp, tmp_path / "r", progress=False, png=False, log=lambda s: None)
    assert json.loads((tmp_path / "r" / "test_0000.json").read_text())["low_confidence_source"] == "default"


def test_bad_input_is_one_line_and_writes_nothing(tiny, tmp_path, capsys):
    out = tmp_path / "o"
    cases = [(f"ckpt={tmp_path / 'missing.ckpt'}", f"error: {tmp_path / 'missing.ckpt'}: checkpoint not found"),
             ("faults=[bump]", "error: faults: unknown fault 'bump'"),
             ("input=" + str(tmp_path / "nowhere"), f"error: {tmp_path / 'nowhere'}: data folder not found"),
             ("mode=fix", "error: mode=fix: expected evaluate or calibrate"),
             ("shape_refine=-1", "error: shape decoder: shape_refine = -1.0, expected >= 0"),
             ("heat_fit=-1", "error: shape decoder: heat_fit = -1.0, expected >= 0 metres"),
             ("heat_fit=wide", "error: heat_fit=wide: expected a radius in metres")]
    for override, line in cases:
        over = [override] if override.startswith("ckpt=") else [f"ckpt={tiny['ckpt']}", override]
        assert main(_cfg(tiny, *over, f"out={out}")) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(line), err
    assert main(_cfg(tiny)) == 1
    assert "robustness needs ckpt=PATH" in capsys.readouterr().err
    assert not out.exists()


# ----------------------------------------------------------------------------- experiment
def _train_cfg(*overrides):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose("train", overrides=list(overrides), return_hydra_config=True)


def test_the_report_label_names_every_aug_file_outside_hydra():
    """A config composed without a Hydra job (a test, a notebook) is labelled by the
    conf/aug file its enabled parts match, for every file of the group; a mix that no
    file holds by its parts."""
    from semkp.robustness.command import _choice
    for path in sorted((Path(CONF_DIR) / "aug").glob("*.yaml")):
        with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
            cfg = compose("train", overrides=[f"aug={path.stem}"])
        assert _choice(cfg, "aug") == path.stem, path.name
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("train", overrides=["aug=scale", "aug.occlusion.enabled=true"])
    assert _choice(cfg, "aug") == "scale+occlusion"
    assert _choice(cfg, "backbone") == "PointNet2"


def test_experiment_robustness_composes_as_the_issues_sweep():
    cfg = _train_cfg("experiment=robustness", "preset=cpu_sweep")
    params = OmegaConf.to_container(cfg.hydra.sweeper.params, resolve=True)
    assert params == {"seed": "1", "backbone": "pointnet2,kpconv", "aug": "none,dropout,calibration,all"}
    assert cfg.task_name == "robustness" and cfg.trainer.max_epochs == 15
    rob = cfg.robustness
    assert rob.calibrate and rob.evaluate and rob.faults == "all"
    assert list(rob.cameras.top) == [9] and list(rob.cameras.right_upper) == [0, 1, 2, 10]
    assert list(rob.fault.kick.severities[1]) == [1, 1] and list(rob.fault.cut.depths) == [0.0, 0.025, 0.05, 0.1]


def test_training_with_experiment_robustness_calibrates_runs_faults_and_reports(tiny, tmp_path):
    """fast_dev_run-style: one batch of each stage, then one validation scan to calibrate
    and one test scan under every fault; semkp.report reads the job folder."""
    from semkp.report import write_report
    from semkp.train import train
    job = tmp_path / "sweep" / "0"
    over = ["experiment=robustness", "preset=cpu_sweep", "backbone=pointnet2", "aug=dropout",
            *TINY_DATA, *TINY_PN2, "~logger", "~callbacks.lr_monitor", "+trainer.enable_progress_bar=false",
            "trainer.enable_model_summary=false", "++trainer.fast_dev_run=true",
            f"data.source.cache_dir={tiny['cache']}", f"paths.output_dir={job}"]
    cfg = _train_cfg(*over)
    metrics = train(cfg)
    ckpt = job / "checkpoints" / "fast_dev_run.ckpt"
    meta = torch.load(ckpt, weights_only=True)["hyper_parameters"]["meta"]
    assert meta["low_confidence_calibration"]["n_scans"] == 1
    if meta["low_confidence_calibration"]["threshold"] is not None:
        assert metrics["robustness/low_confidence"] == pytest.approx(meta["low_confidence"])
    res = json.loads((job / "robustness" / "robustness.json").read_text())
    assert res["n_scans"] == 1 and res["checkpoints"][0]["label"] == "PointNet2 aug=dropout"
    assert res["checkpoints"][0]["threshold_source"] == ("checkpoint" if "low_confidence" in meta else "default")
    assert "robustness/drop_keypoint/2_cameras" in metrics
    # a multirun folder as Hydra writes it, for semkp.report
    (job / ".hydra").mkdir()
    (job / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(["backbone=pointnet2", "aug=dropout"]))
    (job / ".hydra" / "hydra.yaml").write_text(yaml.safe_dump({"hydra": {"runtime": {"choices": {
        "backbone": "pointnet2", "aug": "dropout", "preset": "cpu_sweep"}}}}))
    (job / ".hydra" / "config.yaml").write_text(yaml.safe_dump({"task_name": "robustness", "seed": 1}))
    (job / "status.json").write_text(json.dumps({"status": "ok", "metrics": metrics}))
    write_report(job.parent, experiments_dir=tmp_path / "experiments")
    text = (tmp_path / "experiments" / "robustness_cpu_sweep" / "report.md").read_text()
    assert "### Robustness to faults of the rig" in text and "*Paper's claim*" in text
    assert "| drop_keypoint | 2 cameras |" in text and "| dropout | 2 cameras |" in text
    # summary.json keeps every fault row, so a committed report outlives its run folder
    summary = json.loads((tmp_path / "experiments" / "robustness_cpu_sweep" / "summary.json").read_text())
    kept = {(r["fault"], r["severity"]) for r in summary["jobs"][0]["robustness"]}
    assert kept == {(r["fault"], r["severity"]) for r in res["checkpoints"][0]["rows"]}


@pytest.mark.slow
def test_experiment_robustness_runs_one_job_end_to_end(tmp_path, tiny):
    sweep = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "semkp.train", "-m", "experiment=robustness", "preset=cpu_sweep",
           "backbone=pointnet2", "aug=all", *TINY_DATA, *TINY_PN2, "++trainer.fast_dev_run=true",
           f"data.source.cache_dir={tiny['cache']}", f"hydra.sweep.dir={sweep}"]
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600,
                       env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    assert (sweep / "0" / "robustness" / "robustness.md").is_file() and not (sweep / "1").exists()
    from semkp.report import main as report_main
    assert report_main([str(sweep), f"experiments={tmp_path / 'exp'}"]) == 0
    text = (tmp_path / "exp" / "robustness_cpu_sweep" / "report.md").read_text()
    assert "### Robustness to faults of the rig" in text and "FAILED" not in text
