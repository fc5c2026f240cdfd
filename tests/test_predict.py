"""semkp.inference.predict and semkp.inference.keypoints on a tiny checkpoint trained in this session."""
from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from semkp import io
from semkp.cli import CONF_DIR
from semkp.errors import SemkpError
from semkp.inference.keypoints import confidence, extract_keypoints, refined_keypoints
from semkp.inference import load_model
from semkp.inference.predict import main, predict_path, read_points
from semkp.scan import CATTLE
from tests.conftest import TINY_DATA, TINY_PN2

REPO = Path(__file__).resolve().parent.parent
MARKER_VERTICES = 42  # semkp.viz.marker_points' default sphere

TINY_TRAIN = [
    *TINY_DATA, "trainer.max_epochs=2", "~logger", "~callbacks.lr_monitor",
    "+trainer.enable_progress_bar=false", "trainer.enable_model_summary=false",
    "backbone=pointnet2", *TINY_PN2,
]
_SESSION: dict = {}


def make_tiny_checkpoint(tmp_path_factory) -> dict:
    """Train a tiny PointNet++ for 2 epochs on the tiny synthetic preset, once per session
    (shared with test_evaluate). Returns ckpt (best), last, root (the data set), cache,
    metrics (train's, incl. test/kp_rmse of the best checkpoint)."""
    if not _SESSION:
        from semkp.train import train
        base = tmp_path_factory.mktemp("tiny_ckpt")
        cache, run = base / "cache", base / "run"
        with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
            cfg = compose("train", overrides=[*TINY_TRAIN, f"data.source.cache_dir={cache}",
                                              f"paths.output_dir={run}"])
        metrics = train(cfg)
        best = sorted((run / "checkpoints").glob("epoch_*.ckpt"))
        root = next(p for p in cache.iterdir() if (p / "synthetic.json").is_file())
        _SESSION.update(ckpt=best[0], last=run / "checkpoints" / "last.ckpt", root=root,
                        cache=cache, metrics=metrics)
    return _SESSION


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    return make_tiny_checkpoint(tmp_path_factory)


def _predict(tiny, inp, out, **kw):
    lines = []
    summary = predict_path(tiny["ckpt"], inp, out, progress=False, log=lines.append, **kw)
    return summary, lines


# ----------------------------------------------------------------------------- outputs
def test_predict_folder_writes_four_outputs_in_schema_order(tiny, tmp_path):
    clouds = tiny["root"] / "test" / io.CLOUDS
    summary, _ = _predict(tiny, tiny["root"] / "test", tmp_path, method="argmax")  # ROOT: clouds/
    plys = sorted(clouds.glob("*.ply"))
    assert summary.done == len(plys) == 4 and not summary.failed
    for ply in plys:
        name = ply.stem
        pts = io.read_ply(ply)["points"]
        kp = io.read_annotations(tmp_path / f"{name}.csv", CATTLE.m)       # 6 rows x,y,z
        info = json.loads((tmp_path / f"{name}.json").read_text())
        assert [k["name"] for k in info["keypoints"]] == list(CATTLE.names)
        assert [k["index"] for k in info["keypoints"]] == list(range(CATTLE.m))
        np.testing.assert_allclose([k["position"] for k in info["keypoints"]], kp, atol=1e-6)
        for k in info["keypoints"]:
            assert 0.0 <= k["confidence"] <= 1.0
            assert k["low_confidence"] == (k["confidence"] < info["low_confidence_threshold"])
            # argmax: the keypoint is the peak point of the cloud the model saw
            np.testing.assert_allclose(pts[k["peak_point"]], k["position"], atol=1e-6)
        assert info["n_points_used"] == info["n_points_input"] == len(pts) == 2048
        cloud = io.read_ply(tmp_path / f"{name}.ply")
        assert cloud["points"].shape == (len(pts) + CATTLE.m * MARKER_VERTICES, 3)
        np.testing.assert_allclose(cloud["points"][:len(pts)], pts)
        header = (tmp_path / f"{name}.ply").read_bytes()[:400]
        assert b"property uchar red" in header and b"property int keypoint" in header
        assert (tmp_path / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*"))  # no temp files left


def test_larger_scan_is_subsampled_like_preprocess_and_refined_is_selectable(tiny, tmp_path):
    src = tiny["root"] / "test" / io.PREPROCESSED / "test_0000.npz"
    scan = io.read_npz(src)
    big = np.concatenate([scan.points, scan.points[:1000] + 0.003])  # 3048 > n_points 2048
    io.write_ply(tmp_path / "in" / "big.ply", big)                  # no camera labels
    s1, _ = _predict(tiny, tmp_path / "in" / "big.ply", tmp_path / "a", method="refined")
    s2, _ = _predict(tiny, tmp_path / "in", tmp_path / "b", method="refined")
    assert s1.done == s2.done == 1
    a = json.loads((tmp_path / "a" / "big.json").read_text())
    assert a["n_points_input"] == 3048 and a["n_points_used"] == 2048
    assert a["method"] == "refined" and a["radius_m"] == 0.03
    assert (tmp_path / "a" / "big.csv").read_text() == (tmp_path / "b" / "big.csv").read_text()
    # the heat goes back to every input point; full_cloud=false keeps the points seen
    assert a["n_points_written"] == 3048
    n_marks = CATTLE.m * MARKER_VERTICES
    assert io.read_ply(tmp_path / "a" / "big.ply")["points"].shape == (3048 + n_marks, 3)
    _predict(tiny, tmp_path / "in" / "big.ply", tmp_path / "c", method="argmax", full_cloud=False)
    c = json.loads((tmp_path / "c" / "big.json").read_text())
    assert c["n_points_written"] == c["n_points_used"] == 2048
    assert io.read_ply(tmp_path / "c" / "big.ply")["points"].shape == (2048 + n_marks, 3)
    _predict(tiny, tmp_path / "in" / "big.ply", tmp_path / "d", method="argmax")
    d = json.loads((tmp_path / "d" / "big.json").read_text())
    for k in d["keypoints"]:  # an argmax keypoint is its peak point, a row of the input scan
        np.testing.assert_allclose(k["position"], big[k["peak_point"]], atol=1e-6)


def test_spread_heat_gives_each_point_its_nearest_seen_points_heat():
    from semkp.inference.predict import spread_heat
    points = np.array([[0.0, 0, 0], [0.4, 0, 0], [0.6, 0, 0], [1.0, 0, 0]])
    heat = np.array([[1.0, 0.2], [0.0, 0.7]])
    out = spread_heat(points, np.array([0, 3]), heat)
    np.testing.assert_array_equal(out, [[1.0, 0.2], [1.0, 0.2], [0.0, 0.7], [0.0, 0.7]])


def test_npz_input_and_model_load_on_cpu(tiny, tmp_path):
    pred = load_model(tiny["ckpt"])
    assert pred.schema.names == CATTLE.names and pred.n_points == 2048
    assert pred.min_points == 256  # the first sampling level of npoint [256, 64, 16, 8]
    assert not pred.net.training and next(pred.net.parameters()).device.type == "cpu"
    summary, _ = _predict(tiny, tiny["root"] / "test" / io.PREPROCESSED / "test_0001.npz", tmp_path)
    assert summary.done == 1 and (tmp_path / "test_0001.png").is_file()


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_predict_on_gpu_matches_cpu(tiny, tmp_path):
    npz = tiny["root"] / "test" / io.PREPROCESSED / "test_0001.npz"
    _predict(tiny, npz, tmp_path / "cpu")
    _predict(tiny, npz, tmp_path / "gpu", device="cuda")
    a, b = (np.loadtxt(tmp_path / d / "test_0001.csv", delimiter=",") for d in ("cpu", "gpu"))
    np.testing.assert_allclose(a, b, atol=1e-3)


# ----------------------------------------------------------------------------- extraction
def _sharp_case(seed=0):
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(*[np.arange(-0.1, 0.1001, 0.006)] * 2, indexing="ij"), -1).reshape(-1, 2)
    points = np.concatenate([g, 0.001 * rng.normal(size=(len(g), 1))], 1)  # a rough plane
    centres = points[rng.choice(len(points), 3, replace=False)]
    d = np.linalg.norm(points[:, None] - centres[None], axis=-1)              # (n, 3)
    heat = np.exp(-(d / 0.004) ** 2)                                          # sharper than spacing
    return torch.tensor(points[None], dtype=torch.float32), torch.tensor(heat[None], dtype=torch.float32)


def test_refined_and_argmax_agree_on_a_sharp_heat_map():
    points, heat = _sharp_case()
    a = extract_keypoints(heat, points, "argmax")
    r = extract_keypoints(heat, points, "refined", radius=0.03)
    assert (r - a).norm(dim=-1).max() < 1e-3  # < 1 mm


def test_refined_is_the_heat_weighted_mean_within_the_radius():
    points = torch.tensor([[[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [0.5, 0, 0]]])
    heat = torch.tensor([[[0.2], [0.8], [0.4], [0.7]]])  # peak at row 1; row 3 is outside
    r = refined_keypoints(heat, points, radius=0.015)
    want = (0.2 * 0.0 + 0.8 * 0.01 + 0.4 * 0.02) / 1.4
    torch.testing.assert_close(r[0, 0], torch.tensor([want, 0, 0]))
    zero = refined_keypoints(torch.zeros(1, 4, 1), points, 0.015)  # no positive heat: the peak
    torch.testing.assert_close(zero[0, 0], points[0, 0])


def test_confidence_is_the_peak_heat_clamped_to_unit_interval():
    heat = torch.tensor([[[0.2, -0.5, 1.7], [0.6, -0.1, 0.3]]])
    torch.testing.assert_close(confidence(heat), torch.tensor([[0.6, 0.0, 1.0]]))


def test_unknown_method_is_a_clear_error():
    points, heat = _sharp_case()
    with pytest.raises(SemkpError, match="keypoint method 'mean'"):
        extract_keypoints(heat, points, "mean")


# ----------------------------------------------------------------------------- bad input
def _cfg(**kw):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("predict", overrides=["progress=false"])
    return OmegaConf.merge(cfg, kw)


def test_missing_and_foreign_checkpoints_are_one_line_each(tiny, tmp_path, capsys):
    scan = tiny["root"] / "test" / io.PREPROCESSED / "test_0000.npz"
    torch.save({"weights": torch.zeros(3)}, tmp_path / "random.pt")
    torch.save({"state_dict": {"w": torch.zeros(1)}, "hyper_parameters": {}}, tmp_path / "nometa.ckpt")
    (tmp_path / "garbage.ckpt").write_bytes(b"not a checkpoint at all")
    torch.save({"state_dict": {}, "f": functools.partial(print)}, tmp_path / "pickled.ckpt")
    cases = {tmp_path / "missing.ckpt": "checkpoint not found",
             tmp_path / "random.pt": "not a Lightning checkpoint",
             tmp_path / "nometa.ckpt": "not a semkp checkpoint",
             tmp_path / "garbage.ckpt": "not a readable PyTorch checkpoint",
             tmp_path / "pickled.ckpt": "checkpoint holds a pickled object (functools.partial)"}
    for ckpt, problem in cases.items():
        assert main(_cfg(ckpt=str(ckpt), input=str(scan), out=str(tmp_path / "o"))) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"error: {ckpt}: {problem}"), err
    assert main(_cfg(ckpt=str(tiny["ckpt"]))) == 1
    assert "predict needs input=PATH" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_bad_scans_fail_alone_in_a_folder_through_the_cli(tiny, tmp_path):
    """NaNs, a far too small scan and a PLY without coordinates: one FAILED line each,
    exit 1, the good scan still predicted, nothing written for the bad ones."""
    inp = tmp_path / "in"
    good = io.read_npz(tiny["root"] / "test" / io.PREPROCESSED / "test_0000.npz").points
    io.write_ply(inp / "good.ply", good, camera=np.zeros(len(good), np.int64))
    nan = good.copy()
    nan[[5, 9]] = np.nan
    io.write_ply(inp / "nans.ply", nan)
    io.write_ply(inp / "small.ply", good[:100])
    (inp / "nocoords.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 2\n"
                                       b"property float a\nproperty float b\nend_header\n1 2\n3 4\n")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "semkp.inference.predict", f"ckpt={tiny['ckpt']}", f"input={inp}",
           f"out={out}", "progress=false"]
    r = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120,
                       env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert r.returncode == 1, r.stderr
    failed = [ln for ln in r.stderr.splitlines() if ln.startswith("FAILED")]
    assert len(failed) == 3, r.stderr
    assert any("nans.ply: 2 of 2048 point(s) have NaN" in ln for ln in failed)
    assert any("small.ply: scan has 100 points, far fewer than the model's input" in ln for ln in failed)
    assert any("nocoords.ply: PLY vertex has no 'x' property" in ln for ln in failed)
    assert "predict: 1 done" in r.stdout
    assert sorted(p.name for p in out.iterdir()) == ["good.csv", "good.json", "good.ply", "good.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in", "out"]  # no Hydra run dir


def test_read_points_of_an_npz_without_vertices(tmp_path):
    np.savez(tmp_path / "x.npz", points=np.zeros((10, 3)))
    with pytest.raises(SemkpError, match="npz has no 'vertices' field"):
        read_points(tmp_path / "x.npz")
