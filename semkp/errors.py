"""The project's own error type.

Every problem with a user's input (a file, a config value) raises `SemkpError` with one
line that names the file and the problem. CLIs catch it, print that line and exit
non-zero; tests assert on the message. Anything else escaping is a bug in semkp.
"""
from __future__ import annotations

from pathlib import Path


class SemkpError(ValueError):
    """Bad input: one clear line naming the file (if any) and the problem."""

    def __init__(self, message: str, path: str | Path | None = None):
        self.path = None if path is None else Path(path)
        self.problem = message
        super().__init__(f"{self.path}: {message}" if self.path is not None else message)
