"""`python -m semkp.shape ckpt=PATH|pretrained`: fit a checkpoint's shape decoder
(conf/shape.yaml). Exits 1 with one line on bad input."""
from __future__ import annotations

import sys

from semkp.errors import SemkpError


def main(cfg) -> int:
    from semkp.shape.store import fit_checkpoint
    err = lambda s: print(s, file=sys.stderr)
    try:
        if cfg.get("ckpt") in (None, "", "???"):
            raise SemkpError("shape needs ckpt=PATH (a checkpoint of semkp.train) or ckpt=pretrained")
        line = fit_checkpoint(cfg, log=err)
    except SemkpError as e:
        err(f"error: {e}")
        return 1
    print(line)
    return 0


if __name__ == "__main__":
    from semkp.cli import hydra_entry
    hydra_entry("shape", main)
