"""Background preprocessing of saved scans (annotate's `preprocess=true`).

A save queues its scan; one worker thread runs `semkp.preprocess.preprocess_scan` on
ROOT/clouds/NAME.ply + ROOT/annotations/NAME.csv into ROOT/preprocessed_data/NAME.npz
(atomic, as `python -m semkp.preprocess` writes it), so a saved scan is ready for
training. One worker: the geodesics of a 20000-point scan take a few seconds of one
core, and the page stays responsive beside one of them.

`status(name)` is None (never queued in this session), or {state: queued | running |
done | failed, message}: the warning of a done scan, the one-line reason of a failed one.
"""
from __future__ import annotations

import threading
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

from semkp import io
from semkp.errors import SemkpError


@dataclass(frozen=True)
class PreprocessSettings:
    """preprocess_scan's arguments (the same keys as conf/preprocess.yaml)."""
    m: int
    n_points: int = 20000
    seed: int = 0
    max_snap_distance: float = 0.05
    target_form: str = "reference"
    eps: float = 10.0
    t_coef: float = 1.0


class PreprocessJobs:
    def __init__(self, root: str | Path, settings: PreprocessSettings):
        self.root = Path(root)
        self.settings = settings
        self._status: dict[str, dict] = {}
        self._lock = threading.Lock()
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="annotate-preprocess")

    def status(self, name: str) -> dict | None:
        with self._lock:
            s = self._status.get(name)
            return None if s is None else dict(s)

    def submit(self, name: str):
        """Queue NAME's preprocessing; returns the Future (tests wait on it)."""
        self._set(name, "queued", None)
        return self._pool.submit(self._run, name)

    def _set(self, name: str, state: str, message: str | None) -> None:
        with self._lock:
            self._status[name] = {"state": state, "message": message}

    def _run(self, name: str) -> None:
        from semkp.preprocess import preprocess_scan
        self._set(name, "running", None)
        ply = self.root / io.CLOUDS / f"{name}.ply"
        csv = self.root / io.ANNOTATIONS / f"{name}.csv"
        out = self.root / io.PREPROCESSED / f"{name}.npz"
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                preprocess_scan(ply, csv, out, **asdict(self.settings))
            except SemkpError as e:
                self._set(name, "failed", str(e))
                return
            except Exception as e:  # a bug: still shown on the page, the worker goes on
                self._set(name, "failed", f"{out}: preprocessing failed "
                                          f"({type(e).__name__}: {e})")
                return
        note = "; ".join(str(w.message) for w in caught) or None
        self._set(name, "done", note)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
