"""`python -m semkp.report DIR [DIR ...] [name=NAME] [experiments=PATH|none]`: semkp.report.cli.main."""
import sys

from semkp.report.cli import main

if __name__ == "__main__":
    sys.exit(main())
