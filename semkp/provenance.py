"""Which code a run ran: a digest of semkp's sources and configs, and the git commit.

Why: a Hydra multirun composes each job's config from conf/ when the job starts, and
imports some modules lazily, so editing the working tree during a sweep makes later
jobs run other code than earlier ones (it happened: a config key added mid-sweep made
seven jobs fail; a changed default would have mixed two versions silently). So every
job records `code_version()` in its status.json, and the jobs of one sweep refuse to
run when the sources changed after the sweep's first job (`check_sweep_code`).
"""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
from pathlib import Path

from semkp.errors import SemkpError

PACKAGE_DIR = Path(__file__).resolve().parent
#: What makes a run: the package's Python sources and the Hydra configs.
SOURCE_GLOBS = (("semkp", PACKAGE_DIR, "**/*.py"), ("conf", PACKAGE_DIR.parent / "conf", "**/*.yaml"))
SWEEP_FILE = "code_version.json"


def source_digests(globs=SOURCE_GLOBS) -> dict[str, str]:
    """{'semkp/x.py': sha256 of its bytes, ...} over the files that make a run."""
    out = {}
    for label, root, pattern in globs:
        root = Path(root)
        for f in sorted(root.glob(pattern)):
            if f.is_file() and "__pycache__" not in f.parts:
                out[f"{label}/{f.relative_to(root).as_posix()}"] = hashlib.sha256(f.read_bytes()).hexdigest()
    return out


def _git(*args: str) -> str | None:
    try:
        r = subprocess.run(["git", *args], cwd=PACKAGE_DIR.parent, capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def code_version(globs=SOURCE_GLOBS, files: bool = False) -> dict:
    """{"digest": one sha256 over every source, "git_commit": HEAD or null, "git_dirty":
    whether semkp/ or conf/ differ from HEAD (null outside git)}; with `files`, also
    the per-file digests."""
    per_file = source_digests(globs)
    digest = hashlib.sha256(json.dumps(per_file, sort_keys=True).encode()).hexdigest()
    commit = _git("rev-parse", "HEAD")
    dirty = None
    if commit:
        status = _git("status", "--porcelain", "--", "semkp", "conf")
        dirty = bool(status) if status is not None else None
    out = {"digest": digest, "git_commit": commit, "git_dirty": dirty}
    if files:
        out["files"] = per_file
    return out


def check_sweep_code(sweep_dir: str | Path, globs=SOURCE_GLOBS) -> dict:
    """The first job of a sweep writes SWEEP/code_version.json; every later job checks
    the sources against it and raises SemkpError naming the files that changed.
    Returns this job's code_version (without per-file digests)."""
    path = Path(sweep_dir) / SWEEP_FILE
    mine = code_version(globs, files=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:  # exclusive create: with parallel launchers exactly one job writes it
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        try:
            first = json.loads(path.read_text())
        except (OSError, ValueError):
            raise SemkpError("unreadable; delete it or start a new hydra.sweep.dir", path) from None
        if first.get("digest") != mine["digest"]:
            theirs, now = first.get("files") or {}, mine["files"]
            changed = sorted(k for k in set(theirs) | set(now) if theirs.get(k) != now.get(k))
            shown = ", ".join(changed[:5]) + (f" and {len(changed) - 5} more" if len(changed) > 5 else "")
            raise SemkpError(
                f"the code changed since this sweep's first job ({shown}), so this job would run "
                "other code than the earlier ones; run sweeps from a checkout nobody edits "
                "(e.g. a git worktree), or start a new hydra.sweep.dir", path)
    else:
        with os.fdopen(fd, "w") as f:
            json.dump(mine, f, indent=1, sort_keys=True)
    return {k: v for k, v in mine.items() if k != "files"}
