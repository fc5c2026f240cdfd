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
