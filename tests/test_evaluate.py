"""semkp.inference.evaluate: numbers by hand, then the whole command on the session's tiny checkpoint."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from semkp import io
from semkp.cli import CONF_DIR
from semkp.inference.evaluate import evaluate, scan_metrics, spearman, summarize
from semkp.scan import CATTLE
from test_predict import make_tiny_checkpoint  # noqa: F401  (the shared session checkpoint)


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    return make_tiny_checkpoint(tmp_path_factory)


def _cfg(tiny, tmp_path, *overrides):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose("evaluate", overrides=[
            "synthetic@data.source.generator=tiny", f"data.source.cache_dir={tiny['cache']}",
            "data.num_workers=0", f"ckpt={tiny['ckpt']}", f"out={tmp_path}", "progress=false",
            *overrides])


# ----------------------------------------------------------------------------- by hand
def test_scan_metrics_by_hand():
    # 4 points on the x axis at 0, 3, 4, 10 cm; 2 keypoints, true at rows 0 and 2.
    points = torch.tensor([[0.0, 0, 0], [0.03, 0, 0], [0.04, 0, 0], [0.10, 0, 0]])
    heat = torch.tensor([[0.1, 0.0], [0.9, 0.2], [0.3, 0.1], [0.0, 0.8]])  # peaks: rows 1, 3
    target = torch.tensor([[1.0, 0.0], [0.5, 0.0], [0.0, 1.0], [0.0, 0.0]])
    r = scan_metrics(heat, points, target, points[[0, 2]], radius=0.015)
    np.testing.assert_allclose(r["errors"]["argmax"], [3.0, 6.0], atol=1e-5)
    # refined: keypoint 0 averages rows 1 (0.9) and 2 (0.3) -> 3.25 cm; keypoint 1 alone
    np.testing.assert_allclose(r["errors"]["refined"], [3.25, 6.0], atol=1e-5)
    np.testing.assert_allclose(r["confidence"], [0.9, 0.8], atol=1e-6)
    sq = (heat - target).square().mean().item()  # (.81+0+.16+.04+.09+.81+0+.64)/8
    assert math.isclose(r["heat_mse"], sq, rel_tol=1e-6) and math.isclose(sq, 2.55 / 8, rel_tol=1e-5)


def test_summary_by_hand():
    errors = np.array([[1.0, 3.0], [6.0, 12.0]])     # 2 scans x 2 keypoints, cm
    conf = np.array([[0.9, 0.7], [0.5, 0.2]])        # strictly falls as the error grows
    s = summarize(errors, conf, np.array([0.01, 0.03]), ["a", "b"], pck_cm=(2, 5, 10))
    o = s["overall"]
    assert math.isclose(o["rmse_cm"], math.sqrt((1 + 9 + 36 + 144) / 4))
    assert (o["pck2"], o["pck5"], o["pck10"]) == (0.25, 0.5, 0.75)
    assert math.isclose(o["heat_mse"], 0.02) and math.isclose(o["mean_confidence"], 0.575)
    assert math.isclose(s["per_keypoint"]["a"]["rmse_cm"], math.sqrt((1 + 36) / 2))
    assert math.isclose(s["per_keypoint"]["b"]["rmse_cm"], math.sqrt((9 + 144) / 2))
    assert s["per_keypoint"]["b"]["pck10"] == 0.5
    assert math.isclose(s["uncertainty"]["spearman_rho"], -1.0)
    assert s["uncertainty"]["pairs"] == 4


def test_spearman_is_nan_when_undefined():
    assert all(math.isnan(v) for v in spearman(np.ones(5), np.arange(5.0)))
    rho, _ = spearman(np.array([0.1, 0.4, 0.2, 0.9]), np.array([1.0, 3.0, 2.0, 8.0]))
    assert math.isclose(rho, 1.0)


# ----------------------------------------------------------------------------- end to end
def test_evaluate_matches_training_test_metrics_and_writes_its_outputs(tiny, tmp_path):
    res = evaluate(_cfg(tiny, tmp_path, "method=argmax"))
    m = tiny["metrics"]  # train() tested the same best checkpoint on the same test cohort
    assert res["n_scans"] == 4 and not res["failed"]
    assert math.isclose(res["overall"]["rmse_cm"], m["test/kp_rmse"], rel_tol=1e-4)
    assert math.isclose(res["overall"]["heat_mse"], m["test/loss"], rel_tol=1e-4)
    for name in CATTLE.names:
        assert math.isclose(res["per_keypoint"][name]["rmse_cm"], m[f"test/kp_rmse/{name}"],
                            rel_tol=1e-4)
    # the tiny checkpoint carries a shape decoder (training fits one): all three are measured
    assert set(res["extraction"]) == {"argmax", "refined", "shape"}
    # one evaluation path: training's test scores both extractions as evaluate does
    for method, prefix in (("argmax", "test"), ("refined", "test/refined")):
        assert math.isclose(res["extraction"][method]["rmse_cm"], m[f"{prefix}/kp_rmse"], rel_tol=1e-4)
        assert math.isclose(res["extraction"][method]["pck10"], m[f"{prefix}/pck10"], rel_tol=1e-4)
    files = {p.name for p in tmp_path.iterdir()}
    assert {"metrics.json", "metrics.md", "per_scan.csv", "error_vs_confidence.png"} <= files
    assert len([f for f in files if f.startswith("best_")]) == 2
    assert len([f for f in files if f.startswith("worst_")]) == 2
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["overall"] == pytest.approx(res["overall"])
    assert -1.0 <= saved["uncertainty"]["spearman_rho"] <= 1.0
    md = (tmp_path / "metrics.md").read_text()
    assert "| **all** |" in md and "PCK@2 cm" in md and "Spearman" in md
    rows = (tmp_path / "per_scan.csv").read_text().splitlines()
    assert len(rows) == 1 + 4 and rows[0].startswith("scan,heat_mse,rmse_cm,argmax_err_cm_")


def test_evaluate_a_folder_of_npz_gives_the_same_numbers(tiny, tmp_path):
    a = evaluate(_cfg(tiny, tmp_path / "a", "n_render=0"))
    b = evaluate(_cfg(tiny, tmp_path / "b", "n_render=0",
                      f"input={tiny['root'] / 'test' / io.PREPROCESSED}"))
    assert b["overall"] == pytest.approx(a["overall"])
    assert b["extraction"]["refined"] == pytest.approx(a["extraction"]["refined"])


def test_evaluate_bad_options_are_clear(tiny, tmp_path):
    from semkp.errors import SemkpError
    with pytest.raises(SemkpError, match="method=median"):
        evaluate(_cfg(tiny, tmp_path, "method=median"))
    with pytest.raises(SemkpError, match="data folder not found"):
        evaluate(_cfg(tiny, tmp_path, f"input={tmp_path / 'nowhere'}"))


def test_cli_body_prints_one_error_line_and_exits_1(tiny, tmp_path, capsys):
    from semkp.inference.evaluate import main
    assert main(_cfg(tiny, tmp_path, f"ckpt={tmp_path / 'missing.ckpt'}")) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {tmp_path / 'missing.ckpt'}: checkpoint not found"]
    assert not list(tmp_path.iterdir())
