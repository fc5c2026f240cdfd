"""Which jobs of a multirun failed, for the CLI's exit status, whatever the launcher.

Every job writes RUN/status.json ("ok" or "failed", semkp.train). With Hydra's basic
launcher the jobs run in the CLI's own process; with joblib (`hydra/launcher=parallel`)
or SLURM they run in other processes or on other machines, so the process that started
the sweep learns of a failure only from those files. `SweepFailures`, a Hydra callback
(conf/hydra/default.yaml), reads them when the multirun ends; `semkp.train` then exits 1
naming the failed jobs.
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback

#: Failed job folders of the multiruns this process started (filled at their end).
FAILED: list[str] = []


def failed_jobs(sweep_dir: str | Path, since: float = 0.0) -> list[str]:
    """The job folders of `sweep_dir` (`<sweep dir>/<job number>/`) whose status.json says
    "failed" and was written at or after `since` (seconds since the epoch; a folder
    reused by an earlier sweep keeps older files, which do not count). Sorted by job
    number; a status.json that cannot be read is skipped."""
    out = []
    for status in Path(sweep_dir).glob("*/status.json"):
        try:
            if status.stat().st_mtime < since:
                continue
            if json.loads(status.read_text()).get("status") == "failed":
                out.append(status.parent)
        except (OSError, ValueError):
            continue
    return [str(p) for p in sorted(out, key=lambda p: (len(p.name), p.name))]  # 2 before 10


class SweepFailures(Callback):
    """Collects the failed jobs of a multirun into `FAILED` when it ends."""

    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        # Resolve the sweep dir before any launcher does: its ${now:} is then cached on
        # the config the launcher and the jobs' configs read, so all name one folder.
        self._sweep_dir = str(config.hydra.sweep.dir)
        self._start = time.time() - 1.0  # file times can be coarser than time.time()

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        FAILED.extend(failed_jobs(self._sweep_dir, since=self._start))
