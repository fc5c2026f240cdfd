"""The transfer benchmark: how a checkpoint holds on test collections that each move one
factor (herd, posture, what the rig sees) beyond the training collection's range.

- `collections`: the factors and their generator edits;
- `run`: generate the collections (cached), score checkpoints on them;
- `report`: transfer.md / transfer.json / transfer.png.

`python -m semkp.transfer ckpt=A [ckpt=B ...]` (see semkp.transfer.run).
"""
from semkp.transfer.collections import FACTORS, REFERENCE, Factor
from semkp.transfer.run import run

__all__ = ["FACTORS", "REFERENCE", "Factor", "run"]
