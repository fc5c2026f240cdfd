"""Studies: scripts that measure a design choice and write their results to experiments/."""
