"""Issue 8: nothing lost on a crash, reruns that agree, every bad input refused clearly.

Real subprocesses are killed with SIGKILL (training mid-epoch, preprocess mid-folder),
resumed or rerun, and compared with uninterrupted runs.
"""
from __future__ import annotations

import csv
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from semkp import io
from semkp.errors import SemkpError
from semkp.train import restore_run, train
from tests.conftest import sphere_points, write_raw_scan
from tests.test_train import BACKBONE, TINY, _cfg, cache_dir  # noqa: F401  (fixture)

REPO = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}
# Slow enough to be killed mid-epoch: 7 steps of one 2048-point scan per epoch.
KILLABLE = [*TINY, *BACKBONE["pointnet2"], "data.batch_size=1", "data.train_points=2048",
            "trainer.max_epochs=3", "+trainer.enable_progress_bar=false",
            "trainer.enable_model_summary=false", "model.image_every_n_epochs=0"]


def _train_cmd(cache, *overrides):
    return [sys.executable, "-m", "semkp.train", *KILLABLE, f"data.source.cache_dir={cache}",
            *overrides]


def _ensure_data(cache):
    """Generate the session's tiny data set in-process (a subprocess would race for it)."""
    from hydra import compose, initialize_config_dir
    from semkp.cli import CONF_DIR
    from semkp.synthetic import ensure_synthetic
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("train", overrides=["synthetic@data.source.generator=tiny"])
    return ensure_synthetic(cfg.data.source.generator, cache, n_jobs=1, progress=False)


def _csv_rows(run):
    return list(csv.DictReader(open(run / "csv" / "metrics.csv")))


def _curve(rows, key):
    return [(int(r["epoch"]), float(r[key])) for r in rows if r.get(key)]


# ----------------------------------------------------------------------------- 1. resume
@pytest.mark.slow
def test_killed_mid_epoch_resumes_to_the_same_final_metrics(tmp_path, cache_dir):
    _ensure_data(cache_dir)
    ref, run = tmp_path / "uninterrupted", tmp_path / "killed"
    r = subprocess.run(_train_cmd(cache_dir, f"hydra.run.dir={ref}"), cwd=REPO, env=ENV,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]

    # Epoch 1 of the killed run sleeps 0.4 s per step (7 steps), so a kill 0.6 s after
    # epoch 0's checkpoint lands inside it even on a loaded machine.
    slow = ["+callbacks.slowdown._target_=tests.slowdown.SleepPerBatch",
            "+callbacks.slowdown.seconds=0.4"]
    proc = subprocess.Popen(_train_cmd(cache_dir, f"hydra.run.dir={run}", *slow), cwd=REPO,
                            env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    last = run / "checkpoints" / "last.ckpt"
    deadline = time.time() + 240
    while not last.is_file() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be killed"
    time.sleep(0.6)  # into the second epoch's training steps
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    state = torch.load(last, weights_only=False)
    assert state["epoch"] == 0, "killed too late: epoch 1 had already ended"
    assert not (run / "status.json").exists()
    rows_before = _csv_rows(run)
    assert _curve(rows_before, "val/loss")[:1] == _curve(_csv_rows(ref), "val/loss")[:1]

    r = subprocess.run([sys.executable, "-m", "semkp.train", f"resume={run}"], cwd=REPO,
                       env=ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads((run / "status.json").read_text())
    want = json.loads((ref / "status.json").read_text())
    assert got["status"] == want["status"] == "ok"
    assert want["metrics"].keys() == got["metrics"].keys()
    worst = max(abs(got["metrics"][k] - v) for k, v in want["metrics"].items())
    print(f"resumed vs uninterrupted: {len(want['metrics'])} final metrics, largest "
          f"difference {worst:.3g}; test/kp_rmse {got['metrics']['test/kp_rmse']:.6f} vs "
          f"{want['metrics']['test/kp_rmse']:.6f}")
    for key, value in want["metrics"].items():
        assert got["metrics"][key] == pytest.approx(value, abs=1e-4), key
    # the curves continue: every epoch once, equal to the uninterrupted run's
    rows = _csv_rows(run)
    for key in ("train/loss", "val/loss", "val/kp_rmse"):
        a, b = _curve(rows, key), _curve(_csv_rows(ref), key)
        assert [e for e, _ in a] == [0, 1, 2], (key, a)
        np.testing.assert_allclose([v for _, v in a], [v for _, v in b], atol=1e-4)
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    acc = EventAccumulator(str(run / "tensorboard")).Reload()
    ref_acc = EventAccumulator(str(ref / "tensorboard")).Reload()
    steps = lambda a: sorted({e.step for e in a.Scalars("val/loss")})
    assert steps(acc) == steps(ref_acc) and len(steps(acc)) == 3


def test_restore_run_takes_the_saved_config_and_refuses_group_changes(tmp_path, cache_dir):
    cfg = _cfg(tmp_path, cache_dir, [*BACKBONE["pointnet2"], "trainer.max_epochs=1", "seed=7"])
    from omegaconf import OmegaConf
    (tmp_path / "checkpoints").mkdir()
    OmegaConf.save(cfg, tmp_path / "config.yaml")
    with pytest.raises(SemkpError, match="no checkpoints/last.ckpt"):
        restore_run(tmp_path)
    (tmp_path / "checkpoints" / "last.ckpt").write_bytes(b"")
    got = restore_run(tmp_path, ["resume=x", "trainer.max_epochs=4"])
    assert got.seed == 7 and got.trainer.max_epochs == 4 and got.ckpt_path == "last"
    assert got.paths.output_dir == str(tmp_path.resolve())
    with pytest.raises(SemkpError, match="keeps its config"):
        restore_run(tmp_path, ["backbone=kpconv"])
    with pytest.raises(SemkpError, match="no config.yaml"):
        restore_run(tmp_path / "nowhere")


def test_restore_run_of_an_older_run_takes_todays_defaults_for_new_model_keys(tmp_path, cache_dir, capsys):
    """A config.yaml written before model.shape_fit_peak and model.shape_fit existed
    resumes with today's values of them (named on stderr); its own values are kept."""
    from omegaconf import OmegaConf
    cfg = _cfg(tmp_path, cache_dir, [*BACKBONE["pointnet2"], "trainer.max_epochs=1", "model.shape_refine=false"])
    OmegaConf.set_struct(cfg, False)
    del cfg.model["shape_fit_peak"], cfg.model["shape_fit"]
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "last.ckpt").write_bytes(b"")
    OmegaConf.save(cfg, tmp_path / "config.yaml")
    got = restore_run(tmp_path)
    assert got.model.shape_fit_peak == "local" and got.model.shape_fit is True
    assert got.model.shape_refine is False            # the run's own value, not today's default
    err = capsys.readouterr().err
    assert "predates model.shape_fit, model.shape_fit_peak" in err and "shape_fit_peak=local" in err
    # an override still applies over it
    assert restore_run(tmp_path, ["model.shape_fit_peak=blend"]).model.shape_fit_peak == "blend"


# ----------------------------------------------------------------------------- 3. files
def _raw_folder(root, n):
    for i in range(n):
        p = sphere_points(4000, seed=i) * [0.4, 0.9, 0.6]
        write_raw_scan(root, f"cow{i}", p, p[[0, 10, 20, 30, 40, 50]] + 0.002,
                       camera=np.arange(len(p)) % 17)


@pytest.mark.slow
def test_killed_preprocess_finishes_the_rest_and_redoes_nothing(tmp_path):
    n = 6
    _raw_folder(tmp_path, n)
    out = tmp_path / io.PREPROCESSED
    cmd = [sys.executable, "-m", "semkp.preprocess", f"root={tmp_path}", "n_jobs=1",
           "n_points=4000", "progress=false"]
    proc = subprocess.Popen(cmd, cwd=REPO, env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while (proc.poll() is None and time.time() < deadline
           and not [f for f in out.glob("*.npz") if not f.name.startswith(".")]):
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = {f.name: f.stat().st_mtime_ns for f in out.glob("cow*.npz")}
    assert 1 <= len(done) < n, "killed too late (or too early)"
    for f in done:
        io.read_npz(out / f)  # whatever is under a final name is complete
    # a killed writer's temp file (pid 4194304 > pid_max: never alive) is cleaned up
    stray = out / f".cow{n - 1}.4194304.abcd1234.tmp.npz"
    stray.write_bytes(b"half a file")
    r = subprocess.run(cmd, cwd=REPO, env=ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert f"{n - len(done)} done, {len(done)} skipped, 0 failed" in r.stdout
    assert sorted(f.name for f in out.iterdir()) == [f"cow{i}.npz" for i in range(n)]
    for f, mtime in done.items():
        assert (out / f).stat().st_mtime_ns == mtime, f"{f} was redone"


def test_stale_temp_files_are_removed_but_live_ones_and_finals_kept(tmp_path):
    dead = tmp_path / ".cow0.4194304.x1.tmp.npz"
    live = tmp_path / f".cow1.{os.getpid()}.x2.tmp.npz"
    final = tmp_path / "cow2.npz"
    for f in (dead, live, final):
        f.write_bytes(b"x")
    assert io.remove_stale_temps(tmp_path) == [dead]
    assert live.exists() and final.exists()
    from semkp.data import find_scans
    assert find_scans(tmp_path) == [final]  # temp files are never taken for scans


def _folder_copy(cache_dir, tmp_path):
    root = _ensure_data(cache_dir)
    dst = tmp_path / "data"
    shutil.copytree(root / "train", dst / "train")
    shutil.copytree(root / "test", dst / "test")
    return dst


@pytest.mark.parametrize("damage", ["truncated", "inconsistent", "nan"])
def test_bad_npz_is_refused_by_train_naming_the_file_and_the_fix(tmp_path, cache_dir, damage):
    root = _folder_copy(cache_dir, tmp_path)
    victim = sorted((root / "train" / io.PREPROCESSED).glob("*.npz"))[3]
    if damage == "truncated":
        victim.write_bytes(victim.read_bytes()[: victim.stat().st_size // 2])
    else:
        with np.load(victim) as z:
            d = dict(z)
        if damage == "inconsistent":
            d["labels"] = d["labels"][:-5]
        else:
            d["vertices"][7] = np.nan
        np.savez(victim, **d)
    from hydra import compose, initialize_config_dir
    from semkp.cli import CONF_DIR
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("train", overrides=[
            *TINY[1:], *BACKBONE["pointnet2"], "data=folder", f"data.source.root={root}",
            "data.source.train=train", "data.source.test=test", "debug=fdr",
            f"paths.output_dir={tmp_path / 'run'}"])
    with pytest.raises(SemkpError, match=r"overwrite=true") as e:
        train(cfg)
    assert str(victim) in str(e.value)
    assert not (tmp_path / "run" / "checkpoints" / "last.ckpt").exists()


# ----------------------------------------------------------------------------- 4. guards
def test_non_finite_loss_stops_with_a_clear_error_and_a_last_good_checkpoint(
        tmp_path, cache_dir, monkeypatch):
    from semkp.module import KeypointModule
    calls = {"n": 0}
    step = KeypointModule._step

    def poisoned(self, batch):
        heat, loss = step(self, batch)
        if self.training:
            calls["n"] += 1
            if calls["n"] == 3:
                loss = loss * float("nan")
        return heat, loss

    monkeypatch.setattr(KeypointModule, "_step", poisoned)
    cfg = _cfg(tmp_path, cache_dir, [*BACKBONE["pointnet2"], "trainer.max_epochs=2"])
    with pytest.raises(SemkpError, match=r"non-finite training loss .* batch 2 .*last_good\.ckpt"
                                         r".*lower the learning rate"):
        train(cfg)
    good = torch.load(tmp_path / "checkpoints" / "last_good.ckpt", weights_only=False)
    assert good["global_step"] == 2
    assert all(torch.isfinite(v).all() for v in good["state_dict"].values() if v.is_floating_point())
    from semkp.inference import load_model
    load_model(tmp_path / "checkpoints" / "last_good.ckpt")  # usable for inference


@pytest.mark.parametrize("overrides, message", [
    (["split.n_train=100"], r"split asks for 100 training scans, but the training cohort .* has 8"),
    (["split.val_fraction=0.95"], r"no training scans left: the training cohort .* has 8 scan"),
    (["keypoints.names=[a,b,c,d,e]", "keypoints.flip_permutation=[0,1,2,3,4]"],
     r"scan has 6 keypoints, the keypoint schema has 5"),
])
def test_bad_split_or_schema_is_refused_before_training(tmp_path, cache_dir, overrides, message):
    cfg = _cfg(tmp_path, cache_dir, [*BACKBONE["pointnet2"], *overrides])
    with pytest.raises(SemkpError, match=message):
        train(cfg)
    assert not (tmp_path / "checkpoints").exists()


# ----------------------------------------------------------------------------- 5. sweeps
FAST = ["trainer.max_epochs=1", "+trainer.limit_train_batches=1", "+trainer.limit_val_batches=1",
        "+trainer.limit_test_batches=1"]


@pytest.mark.slow
def test_multirun_with_a_failing_job_runs_the_others_and_reports_it(tmp_path, cache_dir):
    _ensure_data(cache_dir)
    sweep = tmp_path / "sweep"
    cmd = _train_cmd(cache_dir, *FAST, "split.n_train=100,2", f"hydra.sweep.dir={sweep}")
    cmd.insert(3, "--multirun")
    r = subprocess.run(cmd, cwd=REPO, env=ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stderr[-3000:]
    bad, ok = (json.loads((sweep / j / "status.json").read_text()) for j in ("0", "1"))
    assert bad["status"] == "failed" and "split asks for 100" in bad["error"]
    assert "\n" not in bad["error"] and bad["metrics"] == {}
    assert "Traceback" in (sweep / "0" / "error.log").read_text()
    assert ok["status"] == "ok" and ok["error"] is None
    assert math.isfinite(ok["metrics"]["test/kp_rmse"])
    assert (sweep / "1" / "checkpoints" / "last.ckpt").is_file()
    assert "1 job(s) failed" in r.stderr


def test_single_run_failure_is_one_line_and_exit_1(tmp_path, cache_dir):
    _ensure_data(cache_dir)
    run = tmp_path / "run"
    r = subprocess.run(_train_cmd(cache_dir, "split.n_train=100", f"hydra.run.dir={run}"),
                       cwd=REPO, env=ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 1
    errors = [line for line in r.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "split asks for 100" in errors[0], r.stderr[-2000:]
    assert "Traceback" not in r.stderr
    assert json.loads((run / "status.json").read_text())["status"] == "failed"


# ----------------------------------------------------------------------------- provenance
def test_a_sweep_refuses_jobs_whose_code_changed_after_its_first_job(tmp_path):
    """The incident behind it: a config key added mid-sweep made the later jobs fail (a
    changed default would have mixed two versions silently)."""
    from semkp.provenance import SWEEP_FILE, check_sweep_code, code_version
    src = tmp_path / "src"
    (src / "pkg").mkdir(parents=True)
    (src / "conf").mkdir()
    (src / "pkg" / "a.py").write_text("x = 1\n")
    (src / "conf" / "train.yaml").write_text("lr: 0.1\n")
    globs = (("semkp", src / "pkg", "**/*.py"), ("conf", src / "conf", "**/*.yaml"))
    sweep = tmp_path / "sweep"
    first = check_sweep_code(sweep, globs)              # the first job writes the record
    assert json.loads((sweep / SWEEP_FILE).read_text())["digest"] == first["digest"]
    assert check_sweep_code(sweep, globs) == first      # an unchanged later job runs
    (src / "conf" / "train.yaml").write_text("lr: 0.2\n")
    with pytest.raises(SemkpError, match=r"code changed since this sweep's first job \(conf/train.yaml\)"):
        check_sweep_code(sweep, globs)
    assert code_version(globs)["digest"] != first["digest"]
    assert check_sweep_code(tmp_path / "new_sweep", globs)["digest"] != first["digest"]  # a new sweep runs


def test_code_version_names_this_checkout():
    from semkp.provenance import code_version
    v = code_version(files=True)
    assert len(v["digest"]) == 64 and "semkp/train.py" in v["files"] and "conf/train.yaml" in v["files"]
    assert v["git_commit"] is None or len(v["git_commit"]) == 40
