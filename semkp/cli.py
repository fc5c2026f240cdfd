"""Shared plumbing of the `python -m semkp.X` Hydra apps."""
from __future__ import annotations

import functools
import sys
from pathlib import Path
from typing import Callable

def _conf_dir() -> str:
    """The repository's conf/ (a source checkout, an editable install), else the copy an
    installed wheel carries as semkp/conf (pyproject.toml's package-dir)."""
    here = Path(__file__).resolve().parent
    repo = here.parent / "conf"
    return str(repo if (repo / "train.yaml").is_file() else here / "conf")


CONF_DIR = _conf_dir()


def hydra_entry(config_name: str, body: Callable[[object], int | None]) -> None:
    """Run `body(cfg)` as a Hydra app on conf/<config_name>.yaml and exit with the
    status it returns (non-zero on bad input)."""
    import hydra

    status = {"rc": 0}

    @hydra.main(version_base="1.3", config_path=CONF_DIR, config_name=config_name)
    def _app(cfg):
        try:
            set_threads(cfg.get("threads"), config_name)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            status["rc"] = 1
            return 1
        status["rc"] = body(cfg) or 0
        return status["rc"]

    _app()
    sys.exit(status["rc"])


def set_threads(threads, app: str) -> int | None:
    """torch's intra-op threads for an app's `threads=` key: None leaves torch's default
    (every core); N sets N. Two jobs run side by side on a 2-core machine each want
    `threads=1`, or their threads spin-wait on each other. Returns the count set (None
    when left). A value that is not a positive whole number raises ValueError naming it."""
    if threads is None:
        return None
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"{app}: threads={threads!r}, expected a positive whole number or null")
    import torch
    torch.set_num_threads(threads)
    return threads


def parse_bool(value) -> bool:
    """true / false: a bool, or a word of a command line (true, 1, yes, on / false, 0, no,
    off, any case) -> bool; ValueError naming the value otherwise."""
    v = str(value).strip().lower()
    if v in ("1", "true", "yes", "on"):
        return True
    if v in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"{value!r}: expected true or false")


@functools.lru_cache(maxsize=None)
def _conf_values(config_name: str) -> dict:
    import yaml
    path = Path(CONF_DIR) / f"{config_name}.yaml"
    data = yaml.safe_load(path.read_text()) or {}
    return {k: v for k, v in data.items() if k not in ("defaults", "hydra")}


def conf_values(config_name: str) -> dict:
    """The top-level values of conf/<config_name>.yaml (its defaults list and hydra
    section left out), for Python callers of what that config drives: the file is the one
    place those defaults are written."""
    import copy
    return copy.deepcopy(_conf_values(config_name))
