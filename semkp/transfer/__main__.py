"""`python -m semkp.transfer ckpt=A [ckpt=B ...]`: see semkp.transfer.run."""
import sys

from semkp.transfer.run import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
