"""`semkp.train` composed from the real config, shrunk to the tiny synthetic preset."""
from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from semkp.cli import CONF_DIR
from semkp.train import train
from tests.conftest import TINY_DATA, TINY_PN2

REPO = Path(__file__).resolve().parent.parent

# Small but real: tiny synthetic cohorts, few points, narrow nets.
TINY = [*TINY_DATA, "trainer.max_epochs=2", "trainer.log_every_n_steps=1"]
BACKBONE = {
    "pointnet2": ["backbone=pointnet2", *TINY_PN2],
    "kpconv": ["backbone=kpconv", "backbone.first_features=16", "backbone.first_grid=0.04"],
}


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    """One generated tiny data set for this module's tests (SEMKP_CACHE for subprocesses),
    the variable restored afterwards: conf/paths reads it, so a leak would move every
    config composed later (tests/test_config_layout.py's snapshot)."""
    d = tmp_path_factory.mktemp("semkp_cache")
    old = os.environ.get("SEMKP_CACHE")
    os.environ["SEMKP_CACHE"] = str(d)
    yield d
    if old is None:
        os.environ.pop("SEMKP_CACHE", None)
    else:
        os.environ["SEMKP_CACHE"] = old


def _cfg(out: Path, cache: Path, overrides: list[str]):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose("train", overrides=[*TINY, f"data.source.cache_dir={cache}",
                                           f"paths.output_dir={out}", *overrides])


@pytest.mark.parametrize("backbone", ["pointnet2", "kpconv"])
def test_fast_dev_run_each_backbone(tmp_path, cache_dir, backbone):
    cfg = _cfg(tmp_path, cache_dir, [*BACKBONE[backbone], "debug=fdr", "aug=all"])
    metrics = train(cfg)
    for key in ("train/loss", "val/loss", "val/kp_rmse", "test/kp_rmse", "test/pck10"):
        assert math.isfinite(metrics[key]), key
    assert 0 <= metrics["test/pck10"] <= 1


def test_two_epochs_write_curves_checkpoints_and_config(tmp_path, cache_dir):
    cfg = _cfg(tmp_path, cache_dir, [*BACKBONE["pointnet2"], "model.image_every_n_epochs=1"])
    metrics = train(cfg)
    assert (tmp_path / "checkpoints" / "last.ckpt").is_file()
    assert len(list((tmp_path / "checkpoints").glob("epoch_*.ckpt"))) == 1  # the best
    assert (tmp_path / "config.yaml").is_file()
    events = list((tmp_path / "tensorboard").rglob("events.out.tfevents.*"))
    assert events, "no TensorBoard event file"
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    acc = EventAccumulator(str(tmp_path / "tensorboard")).Reload()
    tags = acc.Tags()
    assert {"train/loss", "val/loss", "val/kp_rmse", "val/kp_rmse_best"} <= set(tags["scalars"])
    assert "val/heat" in tags["images"]
    assert any(t.startswith("val/heat_cloud") for t in tags["tensors"]), tags["tensors"]
    assert len(acc.Scalars("val/loss")) == 2  # one per epoch
    csv = (tmp_path / "csv" / "metrics.csv").read_text()
    assert "val/kp_rmse" in csv.splitlines()[0]
    assert metrics["val/kp_rmse_best"] <= metrics["val/kp_rmse"] + 1e-6


def test_test_curve_is_the_test_loss_per_epoch_and_never_picks_the_checkpoint(tmp_path, cache_dir):
    """data.test_curve=-1 evaluates every test scan after each epoch (the paper's figure).
    With one epoch the best checkpoint is that epoch's, so the final test loss must equal
    the curve's only point; the checkpoint is still chosen on val/kp_rmse. The curve is of
    the single pass (as training's losses), so the test is too here (test/* are
    mirror-averaged by default, semkp.models.mirror)."""
    cfg = _cfg(tmp_path, cache_dir, [*BACKBONE["pointnet2"], "trainer.max_epochs=1", "data.test_curve=-1",
                                     "model.test_mirror=false"])
    metrics = train(cfg)
    import csv
    rows = list(csv.DictReader(open(tmp_path / "csv" / "metrics.csv")))
    curve = [float(r["test_curve/loss"]) for r in rows if r.get("test_curve/loss")]
    assert len(curve) == 1
    assert curve[0] == pytest.approx(metrics["test/loss"], rel=1e-5)
    assert any(r.get("test_curve/kp_rmse") for r in rows)
    assert not any(k.startswith(("val/loss/", "test_curve/loss/")) for k in rows[0])  # no loader suffixes
    assert cfg.callbacks.model_checkpoint.monitor == "val/kp_rmse"


def test_test_curve_takes_an_even_spread_of_the_test_cohort(tmp_path, cache_dir):
    from hydra.utils import instantiate
    from semkp.errors import SemkpError
    cfg = _cfg(tmp_path, cache_dir, [*BACKBONE["pointnet2"], "data.test_curve=2", "data.num_workers=0"])
    dm = instantiate(cfg.data)
    dm.setup()
    test = dm.files["test"]
    assert dm.files["test_curve"] == [test[0], test[-1]]
    assert len(dm.val_dataloader()) == 2 and dm.val_loader_names == ["val", "test_curve"]
    with pytest.raises(SemkpError, match="data.test_curve = -3"):
        instantiate(cfg.data, _partial_=True)(test_curve=-3)  # as semkp.train builds it


def test_folder_data_checkpoint_carries_the_scans_point_count(tmp_path, cache_dir):
    """data=folder has no generator config: the meta's n_points (what predict subsamples
    to) comes from the training scans themselves."""
    from semkp.synthetic import ensure_synthetic, load_preset
    root = ensure_synthetic(load_preset("tiny"), cache_dir, progress=False, log=lambda s: None)
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("train", overrides=[
            "data=folder", f"data.source.root={root}", *TINY_DATA[1:], "trainer.log_every_n_steps=1",
            *BACKBONE["pointnet2"], "trainer.max_epochs=1", "test=false", f"paths.output_dir={tmp_path}"])
    train(cfg)
    ckpt = torch.load(tmp_path / "checkpoints" / "last.ckpt", weights_only=True)
    assert ckpt["hyper_parameters"]["meta"]["n_points"] == 2048  # the tiny preset's scans


def test_bad_checkpoint_path_is_one_clear_error(tmp_path, cache_dir):
    from semkp.errors import SemkpError
    cfg = _cfg(tmp_path, cache_dir, [*BACKBONE["pointnet2"], "ckpt_path=last"])
    with pytest.raises(SemkpError, match="no last checkpoint"):
        train(cfg)


@pytest.mark.slow
def test_resume_from_last_checkpoint_continues_the_run(tmp_path, cache_dir):
    cfg = _cfg(tmp_path, cache_dir, [*BACKBONE["pointnet2"], "trainer.max_epochs=1", "test=false"])
    train(cfg)
    first = torch.load(tmp_path / "checkpoints" / "last.ckpt", weights_only=False)
    assert first["epoch"] == 0
    cfg = _cfg(tmp_path, cache_dir, [*BACKBONE["pointnet2"], "trainer.max_epochs=2",
                                     "ckpt_path=last", "test=false"])
    train(cfg)
    second = torch.load(tmp_path / "checkpoints" / "last.ckpt", weights_only=False)
    assert second["epoch"] == 1 and second["global_step"] == 2 * first["global_step"]


@pytest.mark.slow
def test_ddp_on_cpu_with_two_processes(tmp_path, cache_dir):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "semkp.train", *TINY, *BACKBONE["pointnet2"],
           "trainer=ddp", "trainer.accelerator=cpu", "trainer.devices=2",
           "trainer.max_epochs=1", f"data.source.cache_dir={cache_dir}",
           f"hydra.run.dir={out}"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "run directory:" in r.stdout
    assert (out / "checkpoints" / "last.ckpt").is_file()
    assert "world_size=2" in r.stderr or "distributed_backend=gloo" in r.stderr


@pytest.mark.slow
def test_same_seed_same_curves_with_two_loader_workers(tmp_path, cache_dir):
    """The augmentation stream depends on (seed, epoch, sample), not on worker scheduling."""
    import csv

    curves = []
    for run in ("a", "b"):
        cfg = _cfg(tmp_path / run, cache_dir, [*BACKBONE["pointnet2"], "data.num_workers=2",
                                               "aug=all", "test=false"])
        train(cfg)
        rows = list(csv.DictReader(open(tmp_path / run / "csv" / "metrics.csv")))
        curves.append([(r["epoch"], r.get("train/loss"), r.get("val/loss"), r.get("val/kp_rmse"))
                       for r in rows])
    assert len(curves[0]) >= 2 and curves[0] == curves[1]
