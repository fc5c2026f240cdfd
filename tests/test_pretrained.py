"""The bundled model (semkp.pretrained): export, the bundle format, `pretrained` as a
checkpoint name in predict / evaluate / annotate, an installed wheel, and the real file.

Until the real model is exported into semkp/pretrained/, every test but the last two
makes a bundle from the tiny checkpoint of this session and points semkp.pretrained at it.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import semkp.pretrained as pretrained
from semkp import io
from semkp.cli import CONF_DIR
from semkp.errors import SemkpError
from semkp.inference import load_model
from semkp.pretrained.export import export, main as export_main
from tests.test_predict import make_tiny_checkpoint

REPO = Path(__file__).resolve().parent.parent
REAL_WEIGHTS = REPO / "semkp" / "pretrained" / "model.pt"  # the bundled model itself


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    return make_tiny_checkpoint(tmp_path_factory)


@pytest.fixture(scope="session")
def bundle(tiny, tmp_path_factory) -> dict:
    """The tiny run exported as a bundle (as semkp.train's CLI ends, with a status.json)."""
    from semkp.provenance import code_version
    from semkp.train import _write_status
    run = tiny["last"].parent.parent
    _write_status(run, "ok", tiny["metrics"], None, code_version())
    out = tmp_path_factory.mktemp("bundle")
    prov = export(run, out_dir=out, cache_dir=tiny["cache"], log=lambda s: None)
    return {"weights": out / "model.pt", "provenance": out / "provenance.json", "prov": prov,
            "run": run}


@pytest.fixture
def bundled(bundle, monkeypatch):
    """semkp.pretrained pointed at the tiny bundle."""
    monkeypatch.setattr(pretrained, "WEIGHTS", bundle["weights"])
    monkeypatch.setattr(pretrained, "PROVENANCE", bundle["provenance"])
    return bundle


def _heat(predictor, points):
    with torch.inference_mode():
        return predictor.net(torch.from_numpy(points)[None], None)


def _test_scan(tiny) -> Path:
    return tiny["root"] / "test" / io.PREPROCESSED / "test_0000.npz"


# ----------------------------------------------------------------------------- export
def test_export_writes_a_weights_only_bundle_and_its_provenance(tiny, bundle):
    from semkp.synthetic import load_preset
    raw = torch.load(bundle["weights"], map_location="cpu", weights_only=True)
    assert set(raw) == {"format", "format_version", "state_dict", "meta"}
    assert raw["format"] == "semkp-weights" and raw["format_version"] == 1
    assert all(isinstance(v, torch.Tensor) for v in raw["state_dict"].values())
    assert not any(k.startswith("net.") for k in raw["state_dict"])
    assert all(v.dtype == torch.float32 for v in raw["state_dict"].values() if v.is_floating_point())
    assert raw["meta"]["backbone"]["_target_"] == "semkp.models.PointNet2"
    size = bundle["weights"].stat().st_size
    assert size <= pretrained.MAX_BYTES
    prov = json.loads(bundle["provenance"].read_text())
    assert prov["sha256"] == hashlib.sha256(bundle["weights"].read_bytes()).hexdigest()
    assert prov["bytes"] == size and prov["checkpoint"] == tiny["ckpt"].name
    assert prov["data"]["kind"] == "synthetic"
    assert prov["data"]["digest"] == load_preset("tiny").digest()  # the run trained on tiny
    assert prov["code"]["digest"] and "git_commit" in prov["code"]
    assert prov["test_metrics"]["test/kp_rmse"] == pytest.approx(tiny["metrics"]["test/kp_rmse"])
    assert prov["config"]["backbone"]["width"] == 0.25
    t = prov["tiny_metrics"]
    assert t["preset"] == "tiny" and t["n_scans"] == 4 and math.isfinite(t["rmse_cm"])
    assert not [p for p in bundle["weights"].parent.iterdir() if p.name.startswith(".")]


def _absolute_paths(node) -> list[str]:
    if isinstance(node, dict):
        return [p for v in node.values() for p in _absolute_paths(v)]
    if isinstance(node, list):
        return [p for v in node for p in _absolute_paths(v)]
    return [node] if isinstance(node, str) and Path(node).is_absolute() else []


def test_provenance_records_no_absolute_path(bundle):
    prov = json.loads(bundle["provenance"].read_text())
    assert not _absolute_paths(prov)
    run = bundle["run"]  # a temporary folder outside the repository: its name
    assert prov["run"] == run.name
    assert prov["config"]["paths"]["output_dir"] == run.name


def test_portable_paths_are_relative_to_the_repository_else_the_run_else_home(tmp_path):
    from semkp.pretrained.export import portable
    repo, run = Path("/src/semkp"), Path("/src/semkp/logs/train/RUN")
    assert portable({"run": str(run), "n": 3, "x": ["rel/dir", f"{run}/checkpoints"]}, repo, run) \
        == {"run": "logs/train/RUN", "n": 3, "x": ["rel/dir", "logs/train/RUN/checkpoints"]}
    elsewhere = Path("/scratch/runs/RUN")
    assert portable(f"{elsewhere}/tensorboard", repo, elsewhere) == "RUN/tensorboard"
    assert portable(str(Path.home() / ".cache" / "semkp"), repo, elsewhere) == "~/.cache/semkp"
    assert portable("/etc/other/file.json", repo, elsewhere) == "file.json"


def test_the_bundle_loads_as_the_checkpoint_it_came_from(tiny, bundle):
    a, b = load_model(bundle["weights"]), load_model(tiny["ckpt"])
    points = io.read_npz(_test_scan(tiny)).points
    assert torch.equal(_heat(a, points), _heat(b, points))
    assert a.schema == b.schema and a.n_points == b.n_points


def test_export_refuses_bad_runs_in_one_line_and_writes_nothing(bundle, tmp_path):
    run, out = tmp_path / "run", tmp_path / "out"
    shutil.copytree(bundle["run"], run)
    status = json.loads((run / "status.json").read_text())
    bad = {"the run did not end well (status 'failed': boom)": {**status, "status": "failed", "error": "boom"},
           "the run has no test metrics": {**status, "metrics": {"train/loss": 1.0}}}
    for problem, written in bad.items():
        (run / "status.json").write_text(json.dumps(written))
        with pytest.raises(SemkpError) as e:
            export(run, out_dir=out, tiny=False)
        assert str(e.value).startswith(f"{run / 'status.json'}: {problem}") and "\n" not in str(e.value)
    (run / "status.json").write_text(json.dumps(status))
    for f in (run / "checkpoints").glob("epoch_*.ckpt"):
        f.unlink()
    with pytest.raises(SemkpError, match="no best checkpoint"):
        export(run, out_dir=out, tiny=False)
    (run / "status.json").unlink()
    with pytest.raises(SemkpError, match="no status.json: not a finished run of semkp.train"):
        export(run, out_dir=out, tiny=False)
    assert not out.exists() or not list(out.iterdir())
    assert export_main([f"run={run}", "colour=red"]) == 2
    assert export_main([f"run={tmp_path / 'nowhere'}"]) == 1


# ----------------------------------------------------------------------------- `pretrained`
def test_predict_without_ckpt_uses_the_bundled_model_and_says_so(tiny, bundled, tmp_path, capsys):
    from semkp.inference.predict import main
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("predict", overrides=["progress=false", f"input={_test_scan(tiny)}",
                                            f"out={tmp_path / 'o'}", "png=false"])
    assert cfg.ckpt is None
    assert main(cfg) == 0
    err = capsys.readouterr().err
    assert f"model: the bundled pretrained model (PointNet2, trained on synthetic data " \
           f"{bundled['prov']['data']['digest']}, test RMSE " in err
    assert str(bundled["weights"]) in err
    info = json.loads((tmp_path / "o" / "test_0000.json").read_text())
    assert info["checkpoint"] == str(bundled["weights"])


def test_evaluate_annotate_and_init_from_accept_the_name_pretrained(tiny, bundled, tmp_path,
                                                                   monkeypatch):
    from semkp.annotate.predictions import resolve_checkpoint
    from semkp.inference.evaluate import default_out_dir, evaluate
    assert resolve_checkpoint("pretrained") == bundled["weights"]
    monkeypatch.chdir(tmp_path)
    assert default_out_dir(bundled["weights"]) == tmp_path / "evaluation_pretrained"
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("evaluate", overrides=["ckpt=pretrained", "progress=false", "n_render=0",
                                             f"input={tiny['root'] / 'test'}"])
    res = evaluate(cfg)
    assert Path(res["out"]) == tmp_path / "evaluation_pretrained"
    assert res["overall"]["rmse_cm"] == pytest.approx(bundled["prov"]["tiny_metrics"]["rmse_cm"])
    from tests.test_init_from import _cfg
    from semkp.train import build_network
    net, report, _ = build_network(_cfg(tiny, tmp_path / "run", "init_from=pretrained"))
    assert report.pretrained and report.checkpoint == str(bundled["weights"])


def test_no_bundled_file_is_one_clear_line(tiny, tmp_path, monkeypatch, capsys):
    from semkp.inference.predict import main
    missing = tmp_path / "pkg" / "model.pt"
    monkeypatch.setattr(pretrained, "WEIGHTS", missing)
    with pytest.raises(SemkpError) as e:
        pretrained.path()
    assert str(e.value).startswith(f"{missing}: no bundled pretrained model in this installation")
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("predict", overrides=["progress=false", f"input={_test_scan(tiny)}",
                                            f"out={tmp_path / 'o'}"])
    assert main(cfg) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {missing}: no bundled pretrained model")
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- installed
def test_the_bundled_model_ships_in_the_wheel_and_loads_from_the_installed_package(bundle, tmp_path):
    """A wheel built from a copy of the sources (with the tiny bundle as the bundled
    model), installed by unpacking it into a folder (a pure-Python wheel's install);
    a fresh interpreter imports semkp from there, not from this source tree."""
    src = tmp_path / "src"
    shutil.copytree(REPO / "semkp", src / "semkp",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "model.pt", "provenance.json"))
    shutil.copytree(REPO / "conf", src / "conf")  # ships as semkp/conf (pyproject.toml)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, src / name)
    shutil.copy(bundle["weights"], src / "semkp" / "pretrained" / "model.pt")
    shutil.copy(bundle["provenance"], src / "semkp" / "pretrained" / "provenance.json")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                        "--no-index", "-q", "-w", str(tmp_path / "dist"), str(src)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    wheel, = (tmp_path / "dist").glob("semkp-*.whl")
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        assert {"semkp/pretrained/model.pt", "semkp/pretrained/provenance.json",
                "semkp/pretrained/__init__.py", "semkp/pretrained/export.py",
                "semkp/conf/train.yaml", "semkp/conf/keypoints/cattle.yaml",
                "semkp/conf/experiment/table_rmse_cell/all_50.yaml"} <= names
        z.extractall(tmp_path / "site")
    code = ("import semkp.pretrained as p, semkp.inference as q, semkp.cli as c; "
            "m = q.load_model('pretrained'); print(p.__file__); print(m.path); print(m.schema.m); "
            "print(c.CONF_DIR)")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                       timeout=120, env={**os.environ, "PYTHONPATH": str(tmp_path / "site"),
                                         "OMP_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr[-2000:]
    module, weights, m, conf = r.stdout.split()
    assert Path(conf) == tmp_path / "site" / "semkp" / "conf"
    assert Path(module) == tmp_path / "site" / "semkp" / "pretrained" / "__init__.py"
    assert Path(weights) == tmp_path / "site" / "semkp" / "pretrained" / "model.pt"
    assert m == "6"


# ----------------------------------------------------------------------------- the real one
needs_real = pytest.mark.skipif(
    not REAL_WEIGHTS.is_file(),
    reason="no bundled model in semkp/pretrained/ yet: `make pretrained`, or "
           "`python -m semkp.pretrained.export run=RUN_DIR` for a finished run")


@needs_real
def test_the_real_bundled_model_is_its_provenances_file():
    prov = json.loads((REAL_WEIGHTS.parent / "provenance.json").read_text())
    assert prov["sha256"] == hashlib.sha256(REAL_WEIGHTS.read_bytes()).hexdigest()
    assert REAL_WEIGHTS.stat().st_size <= pretrained.MAX_BYTES
    assert prov["data"]["digest"] and prov["test_metrics"]["test/kp_rmse"] > 0
    assert load_model(REAL_WEIGHTS).schema.m == len(prov["keypoints"])
    assert not _absolute_paths(prov), "provenance.json names a machine's absolute path"


@pytest.mark.slow
@needs_real
def test_the_real_bundled_model_reproduces_its_recorded_tiny_metrics(tmp_path, monkeypatch):
    """`semkp.inference.evaluate ckpt=pretrained` on the tiny preset's test cohort gives the
    numbers recorded at export (within rounding)."""
    from semkp.inference.evaluate import evaluate
    from semkp.synthetic import load_preset
    monkeypatch.setattr(pretrained, "WEIGHTS", REAL_WEIGHTS)
    recorded = json.loads((REAL_WEIGHTS.parent / "provenance.json").read_text()).get("tiny_metrics")
    assert recorded, "provenance.json has no tiny_metrics: export again without tiny=false"
    assert recorded["digest"] == load_preset("tiny").digest(), (
        "the tiny synthetic preset changed since the bundled model was exported: its recorded "
        "metrics are of other scans; export it again")
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("evaluate", overrides=[
            "ckpt=pretrained", "progress=false", "n_render=0", "synthetic@data.source.generator=tiny",
            f"data.source.cache_dir={tmp_path / 'cache'}", f"out={tmp_path / 'eval'}"])
    res = evaluate(cfg)
    assert res["n_scans"] == recorded["n_scans"]
    o = res["overall"]
    assert o["rmse_cm"] == pytest.approx(recorded["rmse_cm"], abs=0.01)
    assert res["extraction"]["argmax"]["rmse_cm"] == pytest.approx(recorded["argmax_rmse_cm"], abs=0.01)
    for k in ("pck2", "pck5", "pck10"):
        assert o[k] == pytest.approx(recorded[k], abs=1e-6)
    assert o["heat_mse"] == pytest.approx(recorded["heat_mse"], rel=1e-3)
