"""`python -m semkp.annotate root=ROOT [ckpt=PATH|pretrained] [port=8765]` (see app.py)."""
from semkp.annotate.app import main
from semkp.cli import hydra_entry

if __name__ == "__main__":
    hydra_entry("annotate", main)
