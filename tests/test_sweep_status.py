"""The multirun's failed jobs, read from their status.json (semkp.sweep_status)."""
from __future__ import annotations

import json
import os
import time
from types import SimpleNamespace

from semkp import sweep_status
from semkp.sweep_status import SweepFailures, failed_jobs


def _job(sweep, name, status, age_s=0.0):
    d = sweep / name
    d.mkdir(parents=True)
    f = d / "status.json"
    f.write_text(json.dumps({"status": status}) if status else "{not json")
    if age_s:
        t = time.time() - age_s
        os.utime(f, (t, t))
    return str(d)


def test_failed_jobs_reads_status_files_in_job_order(tmp_path):
    sweep = tmp_path / "sweep"
    j10 = _job(sweep, "10", "failed")
    _job(sweep, "0", "ok")
    j2 = _job(sweep, "2", "failed")
    _job(sweep, "3", None)               # unreadable: skipped
    j4 = _job(sweep, "4", "failed", age_s=3600)  # an earlier sweep's job in the same folder
    (sweep / "5").mkdir()                # a job killed before it wrote a status
    assert failed_jobs(sweep) == [j2, j4, j10]
    assert failed_jobs(sweep, since=time.time() - 60) == [j2, j10]
    assert failed_jobs(tmp_path / "missing") == []


def test_callback_collects_the_failures_of_the_sweep_it_saw_start(tmp_path, monkeypatch):
    monkeypatch.setattr(sweep_status, "FAILED", [])
    sweep = tmp_path / "sweep"
    _job(sweep, "1", "failed", age_s=3600)  # before the multirun started
    cfg = SimpleNamespace(hydra=SimpleNamespace(sweep=SimpleNamespace(dir=str(sweep))))
    cb = SweepFailures()
    cb.on_multirun_start(cfg)
    new = _job(sweep, "0", "failed")
    cb.on_multirun_end(cfg)
    assert sweep_status.FAILED == [new]
