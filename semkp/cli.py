"""Shared plumbing of the `python -m semkp.X` Hydra apps."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Callable

CONF_DIR = str(Path(__file__).resolve().parent.parent / "conf")


def hydra_entry(config_name: str, body: Callable[[object], int | None]) -> None:
    """Run `body(cfg)` as a Hydra app on conf/<config_name>.yaml and exit with the
    status it returns (non-zero on bad input)."""
    import hydra

    status = {"rc": 0}

    @hydra.main(version_base="1.3", config_path=CONF_DIR, config_name=config_name)
    def _app(cfg):
        status["rc"] = body(cfg) or 0
        return status["rc"]

    _app()
    sys.exit(status["rc"])
