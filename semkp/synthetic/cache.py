"""The embedded default data set: generated once into a cache folder keyed by the
generator config, reused after.

    CACHE/<digest>/train/{clouds,annotations,preprocessed_data}/...
    CACHE/<digest>/test/...
    CACHE/<digest>/synthetic.json      the config it was made from

Generation writes into CACHE/.<digest>.partial-<pid> and renames it to CACHE/<digest>
only when every cohort is complete, so a killed generation never looks complete. The
next call adopts the partial folder of a dead process and goes on where it stopped:
each scan's files are written atomically and kept once there (generate_cohort skips
scans whose PLY and CSV exist, preprocess those whose npz is up to date), so the result
is the same bytes as an uninterrupted run. Partial folders of dead processes for other
configs are removed; those of live processes (a concurrent generation) are left alone.
"""
from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

from semkp.errors import SemkpError
from semkp.io import pid_alive, remove_stale_temps
from semkp.synthetic.config import parse_config
from semkp.synthetic.generate import generate_dataset


def default_cache_dir() -> Path:
    """$SEMKP_CACHE, else $XDG_CACHE_HOME/semkp/synthetic, else ~/.cache/semkp/synthetic."""
    if os.environ.get("SEMKP_CACHE"):
        return Path(os.environ["SEMKP_CACHE"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base).expanduser() / "semkp" / "synthetic"


def ensure_synthetic(generator_cfg, cache_dir: str | Path | None = None, n_jobs: int = 1,
                     progress: bool = True, log=None) -> Path:
    """ROOT of the synthetic data set for `generator_cfg` (a mapping or Hydra node as in
    conf/synthetic/*.yaml), generating it on first use. ROOT holds one folder per
    cohort in the original layout. Raises SemkpError on a bad config or an unusable
    cache folder."""
    g = parse_config(generator_cfg)
    cache = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    root = cache / g.digest()
    if (root / "synthetic.json").is_file():
        return root
    log = log or (lambda s: print(s, file=sys.stderr))
    try:
        cache.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SemkpError(f"cannot create the synthetic cache folder ({e.strerror or e})",
                         cache) from None
    tmp = cache / f".{g.digest()}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    resumed = _adopt_dead_partial(cache, g.digest(), tmp)
    n = sum(c for _, c in g.cohorts)
    log(f"synthetic data: generating {n} scans into {root} (first use of this config"
        + (", resuming a killed generation)" if resumed else ")"))
    # A failed or interrupted generation leaves `tmp` for the next call to resume.
    generate_dataset(g, tmp, n_jobs=n_jobs, progress=progress, log=log)
    try:
        os.replace(tmp, root)
    except OSError:
        if not (root / "synthetic.json").is_file():  # not another process's copy
            raise
        shutil.rmtree(tmp, ignore_errors=True)
    return root


def _adopt_dead_partial(cache: Path, digest: str, tmp: Path) -> bool:
    """Move the newest partial folder of `digest` left by a dead process to `tmp`
    (clearing the temp files its killed writers left); delete every other partial
    folder of a dead process. True when one was adopted."""
    dead = []
    for d in cache.glob(".*.partial-*"):
        pid = d.name.rsplit("-", 1)[1]
        if d.is_dir() and pid.isdigit() and not pid_alive(int(pid)):
            dead.append(d)
    mine = sorted((d for d in dead if d.name.startswith(f".{digest}.partial-")),
                  key=lambda d: d.stat().st_mtime, reverse=True)
    adopted = False
    if mine:
        try:
            os.replace(mine[0], tmp)
            adopted = True
        except OSError:  # another process adopted it first
            pass
    for d in dead:
        if d.exists() and d != tmp:
            shutil.rmtree(d, ignore_errors=True)
    if adopted:
        for sub in tmp.glob("*/*"):
            if sub.is_dir():
                remove_stale_temps(sub)
    return adopted
