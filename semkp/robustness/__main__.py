"""`python -m semkp.robustness ...`: the command of semkp.robustness.command."""
import sys

from semkp.cli import hydra_entry
from semkp.robustness.command import cli_arguments, main

sys.argv = [sys.argv[0], *cli_arguments(sys.argv[1:])]
hydra_entry("robustness", main)
