"""The paper's sweeps (conf/experiment/), the launchers and `semkp.report`.

Compose checks run in-process; the end-to-end runs are real `python -m semkp.train -m`
multiruns on the tiny synthetic preset, each narrowed to one job by single-value
overrides (a command-line value replaces the experiment's hydra.sweeper.params entry).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from semkp.cli import CONF_DIR
from semkp.report import main as report_main, read_sweep, write_report
from tests.conftest import TINY_DATA, TINY_PN2

REPO = Path(__file__).resolve().parent.parent

TINY = [
    *TINY_DATA,
    "trainer.log_every_n_steps=1",
    *TINY_PN2,
    "model.image_every_n_epochs=0",
    "split.n_train=4",          # the tiny training cohort has 8 scans (n50 etc. ask for more)
]

SWEEPS = {
    "ablation_aug": {"backbone": "pointnet2,kpconv",
                     "aug": "none,calibration,dropout,scale,flip,shear_forward,shear_sideway,all"},
    "table_rmse": {"backbone": "pointnet2,kpconv",
                   "experiment/table_rmse_cell": "none_50,all_50,all_150,none_150"},
    "sampling_study": {"backbone": "pointnet2,kpconv", "split": "n200,n100,n50", "aug": "all,none"},
}


@pytest.fixture(scope="session")
def sweep_cache(tmp_path_factory):
    """One tiny data set for this module's subprocesses."""
    return tmp_path_factory.mktemp("semkp_sweep_cache")


def _compose(overrides):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose("train", overrides=list(overrides), return_hydra_config=True)


def _multirun(sweep_dir: Path, cache: Path, args: list[str], timeout: int = 300):
    cmd = [sys.executable, "-m", "semkp.train", "-m", *TINY, *args,  # args win over TINY
           f"data.source.cache_dir={cache}", f"hydra.sweep.dir={sweep_dir}"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "SEMKP_CACHE": str(cache)}
    return subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout, env=env)


# ----------------------------------------------------------------------------- compose
@pytest.mark.parametrize("name", sorted(SWEEPS))
def test_experiment_composes_as_a_multirun_of_the_papers_cells(name):
    cfg = _compose([f"experiment={name}"])
    assert str(cfg.hydra.mode) == "RunMode.MULTIRUN"
    params = OmegaConf.to_container(cfg.hydra.sweeper.params, resolve=True)
    assert params == {"seed": "1", **SWEEPS[name]}
    assert cfg.task_name == name and name in cfg.tags and cfg.seed == 1
    # the paper's setting by default: batch 1, every point, SGD, 50 epochs
    assert cfg.hydra.runtime.choices.preset == "paper"
    assert (cfg.data.batch_size, cfg.data.train_points) == (1, 20000)
    assert cfg.optim.optimizer._target_ == "torch.optim.SGD"
    assert cfg.trainer.max_epochs == 50


def test_cpu_sweep_preset_and_seeds_option():
    cfg = _compose(["experiment=ablation_aug", "preset=cpu_sweep", "seeds=3"])
    assert cfg.hydra.sweeper.params.seed == "1,2,3"
    assert cfg.trainer.max_epochs == 15 and cfg.data.train_points == 8192
    assert cfg.optim.optimizer._target_ == "torch.optim.AdamW"
    assert cfg.hydra.runtime.choices.preset_backbone == "cpu_sweep_pointnet2"
    assert list(cfg.backbone.npoint) == [1024, 256, 64, 16] and cfg.backbone.width == 0.5
    kp = _compose(["experiment=sampling_study", "preset=cpu_sweep", "backbone=kpconv"])
    # the 4 cm grid keeps KPConv's sweeps within 90 min; preset=cpu keeps 3 cm
    assert kp.backbone.first_features == 32 and kp.backbone.first_grid == 0.04
    kp_cpu = _compose(["experiment=sampling_study", "preset=cpu", "backbone=kpconv"])
    assert kp_cpu.backbone.first_features == 32 and kp_cpu.backbone.first_grid == 0.03


@pytest.mark.parametrize("cell, aug, epochs, cpu_epochs", [
    ("none_50", "none", 50, 15), ("all_50", "all", 50, 15), ("all_150", "all", 150, 45),
    ("none_150", "none", 150, 45)])
def test_table_rmse_cells(cell, aug, epochs, cpu_epochs):
    over = ["experiment=table_rmse", f"experiment/table_rmse_cell={cell}"]
    cfg = _compose(over)
    assert cfg.hydra.runtime.choices.aug == aug and cfg.trainer.max_epochs == epochs
    assert _compose([*over, "preset=cpu_sweep"]).trainer.max_epochs == cpu_epochs


def test_launchers_compose():
    par = _compose(["experiment=sampling_study", "hydra/launcher=parallel"]).hydra.launcher
    assert par._target_.endswith("JoblibLauncher") and par.n_jobs == 2
    slurm = _compose(["experiment=table_rmse", "hydra/launcher=slurm", "trainer=gpu"])
    lau = slurm.hydra.launcher
    assert lau._target_.endswith("SlurmLauncher")
    assert (lau.gpus_per_node, lau.tasks_per_node, lau.nodes) == (1, 1, 1)
    assert OmegaConf.to_container(lau, resolve=False)["submitit_folder"] == "${hydra.sweep.dir}/.submitit/%j"
    # each job its own folder under the sweep's
    assert OmegaConf.to_container(slurm.hydra.sweep, resolve=False)["subdir"] == "${hydra.job.num}"
    loc = _compose(["hydra/launcher=local"]).hydra.launcher
    assert loc._target_.endswith("BasicLauncher")


# ----------------------------------------------------------------------------- end to end
ONE_JOB = {
    "ablation_aug": ["backbone=pointnet2", "aug=none"],
    "table_rmse": ["backbone=pointnet2", "experiment/table_rmse_cell=all_150"],
    "sampling_study": ["backbone=pointnet2", "split=n50", "aug=all", "preset=cpu_sweep"],
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(ONE_JOB))
def test_each_experiment_runs_one_job_end_to_end(tmp_path, sweep_cache, name):
    sweep = tmp_path / "sweep"
    r = _multirun(sweep, sweep_cache, [f"experiment={name}", *ONE_JOB[name], "++trainer.fast_dev_run=true"])
    assert r.returncode == 0, r.stderr[-3000:]
    status = json.loads((sweep / "0" / "status.json").read_text())
    assert status["status"] == "ok" and "test/loss" in status["metrics"]
    assert not (sweep / "1").exists()  # narrowed to one job
    write_report(sweep, experiments_dir=tmp_path / "experiments")
    text = (tmp_path / "experiments" / name / "report.md").read_text() if name != "sampling_study" \
        else (tmp_path / "experiments" / f"{name}_cpu_sweep" / "report.md").read_text()
    title = {"ablation_aug": "Ablation", "table_rmse": "Table I", "sampling_study": "Table II"}[name]
    assert title in text and "FAILED" not in text


@pytest.mark.slow
def test_joblib_launcher_runs_jobs_with_loader_workers_and_reports_failures(tmp_path, sweep_cache):
    """hydra/launcher=parallel: jobs in joblib processes, each with a loader worker (the
    workers need the platform's start method, not loky's); a job that fails there still
    makes the CLI exit 1 and name it."""
    sweep = tmp_path / "sweep"
    r = _multirun(sweep, sweep_cache, ["experiment=sampling_study", "preset=cpu_sweep", "backbone=pointnet2",
                                       "split=n50", "aug=none", "split.n_train=4,50", "data.num_workers=1",
                                       "hydra/launcher=parallel", "hydra.launcher.n_jobs=2",
                                       "++trainer.fast_dev_run=true"])
    assert "Joblib" in r.stdout + r.stderr
    assert json.loads((sweep / "0" / "status.json").read_text())["status"] == "ok", r.stderr[-3000:]
    assert json.loads((sweep / "1" / "status.json").read_text())["status"] == "failed"
    assert r.returncode == 1
    assert f"error: 1 job(s) failed: {sweep / '1'}" in r.stderr


# ----------------------------------------------------------------------------- report
@pytest.fixture(scope="module")
def real_sweep(tmp_path_factory, sweep_cache):
    """A real 4-job multirun, 3 epochs each: aug {all, none} x n_train {4, 50}; the two
    n_train=50 jobs fail (the tiny cohort has 8 scans). Each n_train is a row of the
    report's tables (the override names it), not more seeds of one cell."""
    sweep = tmp_path_factory.mktemp("report") / "sweep"
    r = _multirun(sweep, sweep_cache, ["experiment=sampling_study", "preset=cpu_sweep", "backbone=pointnet2",
                                       "split=n50", "aug=all,none", "split.n_train=4,50",
                                       "trainer.max_epochs=3"])
    assert r.returncode == 1, r.stderr[-3000:]  # the sweep ran to its end and says jobs failed
    assert "2 job(s) failed" in r.stderr
    return sweep


def test_report_writes_tables_and_plots_and_shows_failures(real_sweep, tmp_path, capsys):
    rc = report_main([str(real_sweep), f"experiments={tmp_path / 'exp'}"])
    assert rc == 0
    for out in (real_sweep / "report", tmp_path / "exp" / "sampling_study_cpu_sweep"):
        assert (out / "loss_curves.png").stat().st_size > 10_000
        text = (out / "report.md").read_text()
        assert "Table II" in text and "| PointNet++ [split.n_train=4] |" in text
        assert "4 samples" in text and "*0.94 / 1.41*" in text  # the paper beside
        assert text.count("| FAILED |") == 2 and "split asks for 50 training scans" in text
        assert "| PointNet++ [split.n_train=50] | FAILED / FAILED |" in text
    summary = json.loads((real_sweep / "report" / "summary.json").read_text())
    ok = [j for j in summary["jobs"] if j["status"] == "ok"]
    assert len(ok) == 2 and all(len(j["curves"]["val/loss"]) == 3 for j in ok)
    assert all(0 < j["final"]["test/loss"] < 1 for j in ok)
    assert "job 1 FAILED" in capsys.readouterr().err
    # every job recorded the code it ran, the same for all (the sweep's first job wrote it)
    first = json.loads((real_sweep / "code_version.json").read_text())["digest"]
    assert {json.loads((real_sweep / str(i) / "status.json").read_text())["code"]["digest"]
            for i in range(4)} == {first}
    assert "Code: every recorded job ran" in (real_sweep / "report" / "report.md").read_text()


def test_report_marks_missing_and_silent_jobs(real_sweep, tmp_path):
    sweep = tmp_path / "sweep"
    shutil.copytree(real_sweep, sweep, ignore=shutil.ignore_patterns("report", "*.ckpt"))
    shutil.rmtree(sweep / "3")                        # never started
    (sweep / "2" / "status.json").unlink()            # died without a word ...
    shutil.rmtree(sweep / "2" / "csv")
    shutil.rmtree(sweep / "2" / "tensorboard")
    jobs = {j.num: j for j in read_sweep(sweep)}
    assert jobs[3].status == "missing" and jobs[2].status == "failed" and jobs[0].status == "ok"
    write_report(sweep, name="t", experiments_dir=None)
    text = (sweep / "report" / "report.md").read_text()
    assert "| MISSING |" in text and "FAILED" in text
    # the aug=none cell has no good job left: FAILED, not an empty cell
    row = next(ln for ln in text.splitlines() if ln.startswith("| PointNet++ [split.n_train=4] |"))
    assert row.rstrip(" |").endswith("FAILED")


def test_report_on_a_folder_that_is_no_multirun_is_one_clear_error(tmp_path, capsys):
    assert report_main([str(tmp_path)]) == 1
    assert "not a multirun directory" in capsys.readouterr().err


# ----------------------------------------------------------------------------- several sweeps
def _fake_job(folder: Path, task: str, choices: dict, overrides: list[str], epochs: int,
              max_epochs, test_rmse: float, sweep_epochs=(30, 90), test_curve: int = 0, code: str = ""):
    """A job folder as semkp.train leaves it (hand-made, so the numbers are known)."""
    import yaml
    (folder / ".hydra").mkdir(parents=True)
    (folder / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(overrides))
    (folder / ".hydra" / "hydra.yaml").write_text(yaml.safe_dump(
        {"hydra": {"runtime": {"choices": {"preset": "cpu_sweep", **choices}}}}))
    (folder / ".hydra" / "config.yaml").write_text(yaml.safe_dump(
        {"task_name": task, "seed": 1, "trainer": {"max_epochs": max_epochs},
         "sweep_epochs": {"short": sweep_epochs[0], "long": sweep_epochs[1]},
         "data": {"test_curve": test_curve}}))
    (folder / "csv").mkdir()
    rows = ["epoch,step,train/loss,val/loss,val/kp_rmse,test_curve/loss"] + \
        [f"{e},{e},{0.01 / (e + 1)},{0.02 / (e + 1)},{20.0 / (e + 1)},{0.03 / (e + 1) if test_curve else ''}"
         for e in range(epochs)]
    (folder / "csv" / "metrics.csv").write_text("\n".join(rows) + "\n")
    (folder / "status.json").write_text(json.dumps(
        {"status": "ok", "metrics": {"test/kp_rmse": test_rmse, "test/loss": 0.002},
         "code": {"digest": code * 8, "git_commit": code * 5, "git_dirty": False} if code else None}))


def test_report_of_two_sweeps_builds_table_one_from_the_ablation_and_the_long_column(tmp_path, capsys):
    abl, long_ = tmp_path / "multiruns" / "ablation", tmp_path / "multiruns" / "all_150"
    rmse = {"none": 9.0, "flip": 8.0, "all": 7.0}
    for i, aug in enumerate(rmse):   # config.yaml holds the interpolation, as semkp.train writes it
        _fake_job(abl / str(i), "ablation_aug", {"backbone": "pointnet2", "aug": aug},
                  [f"aug={aug}", "backbone=pointnet2"], 30, "${oc.select:sweep_epochs.short,50}", rmse[aug])
    _fake_job(long_ / "0", "table_rmse",
              {"backbone": "pointnet2", "aug": "all", "experiment/table_rmse_cell": "all_150"},
              ["experiment/table_rmse_cell=all_150", "backbone=pointnet2"], 90,
              "${oc.select:sweep_epochs.long,150}", 6.5)
    rc = report_main([str(abl), str(long_), f"experiments={tmp_path / 'exp'}"])
    assert rc == 0, capsys.readouterr().err
    out = tmp_path / "multiruns" / "report_table_rmse_cpu_sweep"
    text = (out / "report.md").read_text()
    assert text == (tmp_path / "exp" / "table_rmse_cpu_sweep" / "report.md").read_text()
    row = next(ln for ln in text.splitlines() if ln.startswith("| PointNet++ |"))
    assert row == "| PointNet++ | 9.00 | 7.00 | 6.50 |"      # none_50, all_50 from the ablation; all_150
    assert "no augmentation, 30 epochs | augmentation, 30 epochs | augmentation, 90 epochs" in text
    assert "| *7.02* | *5.76* | *5.60* |" in text
    assert "Columns filled by the runs of `ablation`" in text
    assert "| ablation/1 |" in text and "| all_150/0 |" in text   # every job listed, flip too
    assert (out / "loss_curves.png").stat().st_size > 10_000


def test_table_one_fourth_column_is_no_augmentation_at_the_long_schedule(tmp_path, capsys):
    """none_150 (the control the paper lacks) comes last; an ablation-style job at the long
    epochs with aug=none fills it too (derive_cell)."""
    abl, long_ = tmp_path / "multiruns" / "ablation", tmp_path / "multiruns" / "long"
    for i, (aug, rmse) in enumerate([("none", 9.0), ("all", 7.0)]):
        _fake_job(abl / str(i), "ablation_aug", {"backbone": "pointnet2", "aug": aug},
                  [f"aug={aug}", "backbone=pointnet2"], 15, "${oc.select:sweep_epochs.short,50}", rmse,
                  sweep_epochs=(15, 45))
    for i, (cell, rmse) in enumerate([("none_150", 8.0), ("all_150", 6.5)]):
        _fake_job(long_ / str(i), "table_rmse",
                  {"backbone": "pointnet2", "aug": cell.split("_")[0], "experiment/table_rmse_cell": cell},
                  [f"experiment/table_rmse_cell={cell}", "backbone=pointnet2"], 45,
                  "${oc.select:sweep_epochs.long,150}", rmse, sweep_epochs=(15, 45))
    assert report_main([str(abl), str(long_), f"experiments={tmp_path / 'exp'}"]) == 0, capsys.readouterr().err
    text = (tmp_path / "exp" / "table_rmse_cpu_sweep" / "report.md").read_text()
    assert ("no augmentation, 15 epochs | augmentation, 15 epochs | augmentation, 45 epochs | "
            "no augmentation, 45 epochs") in text
    row = next(ln for ln in text.splitlines() if ln.startswith("| PointNet++ |"))
    assert row == "| PointNet++ | 9.00 | 7.00 | 6.50 | 8.00 |"
    assert "| *7.02* | *5.76* | *5.60* |  |" in text      # the paper has no fourth column
    # a single ablation sweep makes no Table I of its own
    write_report(abl, name="abl", experiments_dir=None)
    alone = (abl / "report" / "report.md").read_text()
    assert "Table I" not in alone and "### Ablation" in alone


def test_jobs_that_set_other_values_get_rows_of_their_own(tmp_path, capsys):
    """Two sweeps of one Table I column, the second with a smaller calibration noise:
    its jobs are another config, so they make their own row instead of pooling with the
    first as more seeds (which read 5.75 ± 1.06 (n=2)). A logging switch
    (data.test_curve) is no other config: that job pools."""
    base, small, logged = (tmp_path / "multiruns" / n for n in ("base", "small", "logged"))
    cell = {"backbone": "kpconv", "aug": "all", "experiment/table_rmse_cell": "all_150"}
    args = ["experiment/table_rmse_cell=all_150", "backbone=kpconv"]
    _fake_job(base / "0", "table_rmse", cell, ["seed=1"] + args, 4, 4, 6.5)
    _fake_job(small / "0", "table_rmse", cell,
              ["seed=1"] + args + ["aug.calibration.rotation_sigma=0.003"], 4, 4, 5.0)
    _fake_job(logged / "0", "table_rmse", cell, ["seed=2"] + args + ["data.test_curve=34"], 4, 4, 6.7)
    exp = tmp_path / "exp"
    assert report_main([str(base), str(small), str(logged), "name=cal", f"experiments={exp}"]) == 0, \
        capsys.readouterr().err
    rows = [ln for ln in (exp / "cal" / "report.md").read_text().splitlines() if ln.startswith("| KPConv")]
    assert rows[:2] == ["| KPConv | 6.60 ± 0.14 (n=2) |",
                        "| KPConv [aug.calibration.rotation_sigma=0.003] | 5.00 |"]
    # read back from the committed summary, the rows stay as they were (no variant twice)
    assert report_main([str(exp / "cal"), "name=cal", f"experiments={tmp_path / 're'}"]) == 0
    again = (tmp_path / "re" / "cal" / "report.md").read_text()
    assert "| KPConv [aug.calibration.rotation_sigma=0.003] | 5.00 |" in again
    assert "| KPConv | 6.60 ± 0.14 (n=2) |" in again


def test_report_refuses_the_same_sweep_twice(tmp_path, capsys):
    _fake_job(tmp_path / "s" / "0", "ablation_aug", {"backbone": "pointnet2", "aug": "none"},
              ["aug=none"], 2, 2, 9.0)
    assert report_main([str(tmp_path / "s"), str(tmp_path / "s")]) == 1
    assert "named twice" in capsys.readouterr().err


def test_a_failed_job_rerun_in_a_later_sweep_is_superseded(tmp_path, capsys):
    """Jobs that failed are rerun into a new folder; the report of both folders takes the
    reruns and lists the failures as superseded, not as FAILED cells."""
    first, rerun = tmp_path / "first", tmp_path / "rerun"
    _fake_job(first / "0", "ablation_aug", {"backbone": "pointnet2", "aug": "none"},
              ["seed=1", "aug=none"], 3, 3, 9.0)
    (first / "1" / ".hydra").mkdir(parents=True)           # aug=flip died at start
    (first / "1" / ".hydra" / "overrides.yaml").write_text("- seed=1\n- aug=flip\n")
    (first / "1" / ".hydra" / "hydra.yaml").write_text(
        "hydra: {runtime: {choices: {backbone: pointnet2, aug: flip, preset: cpu_sweep}}}\n")
    (first / "1" / "status.json").write_text(json.dumps({"status": "failed", "error": "TypeError: boom"}))
    _fake_job(rerun / "0", "ablation_aug", {"backbone": "pointnet2", "aug": "flip"},
              ["aug=flip", "seed=1"], 3, 3, 8.0)
    assert report_main([str(first), str(rerun), "experiments=none"]) == 0  # the name: the experiment's
    captured = capsys.readouterr()
    assert "FAILED" not in captured.err
    assert "(2 of 2 jobs ok; 1 failed job(s) superseded by reruns)" in captured.out
    text = (tmp_path / "report_ablation_aug_cpu_sweep" / "report.md").read_text()
    flip = next(ln for ln in text.splitlines() if ln.startswith("| flip |"))
    assert flip.endswith("| 8.00 |") and "FAILED" not in flip
    assert "| first/1 | " in text and "SUPERSEDED" in text and "TypeError: boom" in text
    assert "2 ok, 1 superseded" in text


def test_report_draws_the_test_curve_where_it_was_logged(tmp_path):
    from semkp.report import read_sweeps
    sweep = tmp_path / "s"
    _fake_job(sweep / "0", "ablation_aug", {"backbone": "pointnet2", "aug": "none"}, ["aug=none"], 3, 3, 9.0)
    _fake_job(sweep / "1", "ablation_aug", {"backbone": "kpconv", "aug": "none"}, ["aug=none", "backbone=kpconv"],
              3, 3, 9.0, test_curve=34)
    jobs = {j.num: j for j in read_sweeps([sweep])}
    assert jobs[1].curves["test_curve/loss"] == {0: 0.03, 1: 0.015, 2: 0.01}
    assert jobs[0].curves["test_curve/loss"] == {}
    write_report(sweep, name="t", experiments_dir=None)
    text = (sweep / "report" / "report.md").read_text()
    assert "Per-epoch test curve (`data.test_curve`): 34 test scans" in text
    from semkp.report import loss_figure
    fig = loss_figure(list(jobs.values()))
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == ["PointNet++: train dashed, validation solid",
                      "KPConv: train dashed, test solid, validation dotted"]
    kp = fig.axes[1]
    solid = [ln for ln in kp.get_lines() if ln.get_linestyle() == "-" and len(ln.get_ydata()) == 3]
    np.testing.assert_allclose(solid[0].get_ydata(), [0.03, 0.015, 0.01])


def test_report_says_when_jobs_ran_different_code(tmp_path):
    sweep = tmp_path / "s"
    for i, (aug, code) in enumerate([("none", "aaaaaaaa"), ("flip", "aaaaaaaa"), ("all", "bbbbbbbb")]):
        _fake_job(sweep / str(i), "ablation_aug", {"backbone": "pointnet2", "aug": aug}, [f"aug={aug}"],
                  2, 2, 9.0, code=code)
    write_report(sweep, name="t", experiments_dir=None)
    text = (sweep / "report" / "report.md").read_text()
    assert "**Code: the jobs ran 2 versions of the code**" in text
    assert "`aaaaaaaaaa, sources aaaaaaaaaa`: jobs 0, 1" in text and "`bbbbbbbbbb, sources bbbbbbbbbb`: jobs 2" in text
    shutil.rmtree(sweep / "2")
    write_report(sweep, name="t", experiments_dir=None)
    assert "Code: every recorded job ran `aaaaaaaaaa, sources aaaaaaaaaa`." in (sweep / "report" / "report.md").read_text()


def test_a_committed_report_merges_with_new_runs_after_its_folders_are_gone(tmp_path, capsys):
    """summary.json keeps what the tables read: the ablation's jobs, read back from the
    committed report, fill Table I beside a new long-column sweep exactly as their folders did."""
    import shutil
    abl, long_ = tmp_path / "multiruns" / "ablation", tmp_path / "multiruns" / "long"
    for i, (aug, rmse) in enumerate([("none", 9.0), ("all", 7.0)]):
        _fake_job(abl / str(i), "ablation_aug", {"backbone": "pointnet2", "aug": aug},
                  [f"aug={aug}", "backbone=pointnet2"], 15, "${oc.select:sweep_epochs.short,50}", rmse,
                  sweep_epochs=(15, 45), code="ab")
    _fake_job(long_ / "0", "table_rmse",
              {"backbone": "pointnet2", "aug": "all", "experiment/table_rmse_cell": "all_150"},
              ["experiment/table_rmse_cell=all_150", "backbone=pointnet2"], 45,
              "${oc.select:sweep_epochs.long,150}", 6.5, sweep_epochs=(15, 45))
    direct = tmp_path / "direct"
    assert report_main([str(abl), str(long_), f"experiments={direct}"]) == 0, capsys.readouterr().err
    exp = tmp_path / "exp"
    assert report_main([str(abl), f"experiments={exp}"]) == 0   # the ablation's committed report
    shutil.rmtree(abl)                                          # ... and its run folders gone
    committed = exp / "ablation_aug_cpu_sweep"
    merged = tmp_path / "merged"
    assert report_main([str(committed), str(long_), f"experiments={merged}"]) == 0, capsys.readouterr().err
    text = (merged / "table_rmse_cpu_sweep" / "report.md").read_text()
    row = next(ln for ln in text.splitlines() if ln.startswith("| PointNet++ |"))
    assert row == "| PointNet++ | 9.00 | 7.00 | 6.50 |"
    assert "no augmentation, 15 epochs | augmentation, 15 epochs | augmentation, 45 epochs" in text
    assert "| ablation_aug_cpu_sweep/0 |" in text and "ab" * 5 in text   # labels and code survive
    # the merged Table I report, itself read back alone, keeps Table I's name
    assert report_main([str(merged / "table_rmse_cpu_sweep"), f"experiments={tmp_path / 're'}"]) == 0
    assert "| PointNet++ | 9.00 | 7.00 | 6.50 |" in (tmp_path / "re" / "table_rmse_cpu_sweep" / "report.md").read_text()
    # one run given twice (its run folder and the committed report made from it) counts once
    assert report_main([str(long_), f"experiments={tmp_path / 'long_exp'}"]) == 0
    long_committed = tmp_path / "long_exp" / "table_rmse_cpu_sweep"
    again = tmp_path / "twice"
    assert report_main([str(committed), str(long_), str(long_committed), f"experiments={again}"]) == 0
    text = (again / "table_rmse_cpu_sweep" / "report.md").read_text()
    assert "| PointNet++ | 9.00 | 7.00 | 6.50 |" in text and "(n=2)" not in text
    assert "the same run as long/0, given twice" in text
    # the summary.json file itself is an input too, and a bad one is one clear error
    assert report_main([str(committed / "summary.json"), f"experiments={tmp_path / 'again'}"]) == 0
    assert (tmp_path / "again" / "ablation_aug_cpu_sweep" / "report.md").read_text().count("| none |") == 1
    bad = tmp_path / "bad" / "summary.json"
    bad.parent.mkdir()
    bad.write_text('{"rows": 1}')
    assert report_main([str(bad)]) == 1
    assert "not a summary.json of semkp.report" in capsys.readouterr().err
