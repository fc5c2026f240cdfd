"""experiment=finetune_study: its configs compose, a job runs, the report reads it."""
from __future__ import annotations

import math
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import semkp.pretrained as pretrained
from semkp.cli import CONF_DIR
from semkp.finetune import check_backbone
from tests.conftest import TINY_DATA, TINY_PN2
from tests.test_pretrained import bundle, tiny  # noqa: F401 (session fixtures)

CELLS = ["zero_shot", *(f"{arm}_{n}" for arm in ("scratch", "finetune") for n in (5, 10, 25, 50))]


def _compose(*overrides, hydra=False):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose("train", overrides=["experiment=finetune_study", *overrides],
                       return_hydra_config=hydra)


def test_the_study_composes_every_cell_with_equal_steps_and_the_bundled_models_network():
    from semkp.synthetic import load_preset, parse_config
    sweep = _compose(hydra=True).hydra.sweeper.params
    assert sweep.finetune_cell.split(",") == CELLS
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        make_train = compose("train")  # what `make pretrained` trains the bundled model with
    for cell in CELLS:
        cfg = _compose(f"finetune_cell={cell}")
        arm, _, n = cell.rpartition("_")
        assert cfg.train is (cell != "zero_shot")
        assert cfg.init_from == (None if arm == "scratch" else "pretrained")
        assert cfg.split.n_train == (None if cell == "zero_shot" else int(n))
        assert cfg.split.val_fraction == 0
        # the same optimiser steps for every N, the schedule counted in steps
        assert cfg.trainer.max_steps == cfg.finetune_steps == 1000 and cfg.trainer.max_epochs == -1
        assert cfg.optim.scheduler.T_max == 1000 and cfg.model.scheduler_interval == "step"
        g = parse_config(cfg.data.source.generator)
        assert dict(g.cohorts) == {"train": 50, "test": 100} and g.seed == 14
        # init_from=pretrained accepts this network
        check_backbone(OmegaConf.to_container(make_train.backbone, resolve=True),
                       OmegaConf.to_container(cfg.backbone, resolve=True), "bundled")
    assert load_preset("finetune_target").digest() != load_preset("default").digest()
    assert _compose("seeds=3", hydra=True).hydra.sweeper.params.seed == "1,2,3"


@pytest.mark.parametrize("cell", ["finetune_5", "zero_shot"])
def test_one_job_runs_with_fast_dev_run_on_the_tiny_data(tiny, bundle, tmp_path, monkeypatch, cell):
    from semkp.train import train
    monkeypatch.setattr(pretrained, "WEIGHTS", bundle["weights"])
    cfg = _compose(f"finetune_cell={cell}", *TINY_DATA, *TINY_PN2, "debug=fdr",
                   f"data.source.cache_dir={tiny['cache']}", f"paths.output_dir={tmp_path}",
                   "~logger", "~callbacks.lr_monitor", "+trainer.enable_progress_bar=false")
    metrics = train(cfg)
    assert math.isfinite(metrics["test/kp_rmse"])
    assert ("train/loss" in metrics) == (cell != "zero_shot")


def test_the_report_tables_both_curves_the_zero_shot_point_and_the_annotations_saved(tmp_path):
    from semkp.report import Job, annotations_matched, finetune_figure, table_finetune
    rmse = {"zero_shot": 20.0, "scratch_5": 30.0, "scratch_10": 20.0, "scratch_25": 12.0,
            "scratch_50": 8.0, "finetune_5": 12.0, "finetune_10": 10.0, "finetune_25": 7.0,
            "finetune_50": 6.0}
    cells = OmegaConf.to_container(_compose().finetune_cells)
    jobs = [Job(tmp_path / str(i), i, [f"finetune_cell={c}"], {}, {
        "finetune_cell": c, "finetune_cells": cells, "finetune_steps": 1000, "task_name": "finetune_study"},
        status="ok", final={"test/kp_rmse": v}) for i, (c, v) in enumerate(rmse.items())]
    text = table_finetune(jobs)
    assert "| 0 (zero-shot: the bundled model) | | 20.00 | |" in text
    assert "| 5 | 30.00 | 12.00 | N = 25 (+20 scans) |" in text
    assert "| 25 | 12.00 | 7.00 | beyond N = 50 (better than every scratch run) |" in text
    assert "ran 1000 optimiser steps" in text
    assert annotations_matched({10: 20.0, 25: 12.0}, 16.0) == pytest.approx(10 * 2.5 ** 0.5)
    assert annotations_matched({10: 20.0, 25: 12.0}, 30.0) is None
    fig = finetune_figure(jobs)
    assert len(fig.axes[0].lines) >= 3


def test_a_job_runs_exactly_finetune_steps_optimiser_steps_and_tests_the_last_weights(
        tiny, bundle, tmp_path, monkeypatch):
    """5 scans in batches of 2 are 3 steps an epoch: 5 steps end inside the second epoch,
    with the cosine schedule at its end (counted in steps) and no validation."""
    import torch
    from semkp.train import train
    monkeypatch.setattr(pretrained, "WEIGHTS", bundle["weights"])
    cfg = _compose("finetune_cell=finetune_5", "finetune_steps=5", *TINY_DATA, *TINY_PN2,
                   f"data.source.cache_dir={tiny['cache']}", f"paths.output_dir={tmp_path}",
                   "~logger", "~callbacks.lr_monitor", "+trainer.enable_progress_bar=false")
    metrics = train(cfg)
    assert math.isfinite(metrics["test/kp_rmse"]) and "val/kp_rmse" not in metrics
    last = torch.load(tmp_path / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    assert last["global_step"] == 5 and last["epoch"] == 1
    sched = last["lr_schedulers"][0]
    assert sched["T_max"] == 5 and sched["last_epoch"] == 5  # stepped per optimiser step
    assert sched["_last_lr"][0] == pytest.approx(0.0, abs=1e-12)
    assert not list((tmp_path / "checkpoints").glob("epoch_*.ckpt"))  # nothing picked on val
    assert last["hyper_parameters"]["meta"]["init_from"]["pretrained"] is True
