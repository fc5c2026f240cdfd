"""The shared plumbing of the Hydra apps (semkp.cli): the `threads=` key."""
from __future__ import annotations

import subprocess
import sys

import pytest
import torch
from omegaconf import OmegaConf

from semkp.cli import conf_values, set_threads


@pytest.fixture
def torch_threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def test_threads_sets_torch_and_null_leaves_it(torch_threads):
    torch.set_num_threads(2)
    assert set_threads(None, "evaluate") is None and torch.get_num_threads() == 2
    assert set_threads(1, "evaluate") == 1 and torch.get_num_threads() == 1


@pytest.mark.parametrize("bad", [0, -2, 1.5, "two", True])
def test_a_bad_thread_count_is_named(bad, torch_threads):
    with pytest.raises(ValueError, match=rf"^robustness: threads={bad!r}, expected a positive whole number or null$"):
        set_threads(bad, "robustness")


@pytest.mark.parametrize("app", ["evaluate", "predict", "robustness", "shape"])
def test_the_inference_apps_have_threads_off_by_default(app):
    assert conf_values(app)["threads"] is None


def test_an_app_without_the_key_reads_none():
    cfg = OmegaConf.create({"device": "cpu"})
    OmegaConf.set_struct(cfg, True)
    assert cfg.get("threads") is None  # what hydra_entry reads for preprocess, realism, annotate


def test_a_bad_value_on_the_command_line_is_one_line_and_exit_1(tmp_path):
    r = subprocess.run([sys.executable, "-m", "semkp.inference.evaluate", "threads=0", f"out={tmp_path / 'o'}"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1
    assert r.stderr.strip().splitlines() == ["error: evaluate: threads=0, expected a positive whole number or null"]
    assert not (tmp_path / "o").exists()


def _train_cfg(torch_threads, devices=1, workers=0):
    return OmegaConf.create({"torch_threads": torch_threads, "trainer": {"devices": devices},
                             "data": {"num_workers": workers}})


def test_train_sets_its_threads_through_the_same_setter(torch_threads, monkeypatch):
    from semkp.train import set_torch_threads
    assert set_torch_threads(_train_cfg(1)) == 1 and torch.get_num_threads() == 1
    # auto: the cores left beside the DataLoader workers, per process, at least one
    monkeypatch.setattr("os.cpu_count", lambda: 8)
    assert set_torch_threads(_train_cfg("auto", devices=2, workers=1)) == 3
    assert set_torch_threads(_train_cfg(None, devices=1, workers=9)) == 1


@pytest.mark.parametrize("bad", [0, -1, 2.5, "many", True])
def test_a_bad_train_thread_count_is_named(bad, torch_threads):
    from semkp.errors import SemkpError
    from semkp.train import set_torch_threads
    with pytest.raises(SemkpError, match=rf"^torch_threads={bad!r}, expected auto or a positive whole number$"):
        set_torch_threads(_train_cfg(bad))


def test_parse_bool_takes_a_command_lines_words_for_true_and_false():
    from semkp.cli import parse_bool
    for v in (True, "true", "1", "YES", " on "):
        assert parse_bool(v) is True
    for v in (False, "false", "0", "No", "off"):
        assert parse_bool(v) is False
    with pytest.raises(ValueError, match="'maybe': expected true or false"):
        parse_bool("maybe")
