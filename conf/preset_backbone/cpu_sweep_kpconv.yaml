# @package backbone
# KPConv for preset=cpu_sweep: preset=cpu's network (conf/backbone/kpconv.yaml's sizes) with a
# 4 cm first grid (3 cm there); not cpu_kpconv.yaml's heat fit: the paper's sweeps keep the
# package's decoder defaults.
#
# Why 4 cm (since 2026-12-18): every sweep of one backbone must finish in 90 min on the
# 2-core machine. At 3 cm a 15-epoch KPConv job took ~5.0 min (aug=none) to ~7 min
# (aug=all), so table_rmse's 6 long jobs (45 epochs, 3 seeds) came to ~110 min. A 4 cm
# grid leaves ~0.6x the level-0 points, and took 3.3 min against 5.0 min on the same job.
# What it costs, measured on that one job (aug=none, seed 1, generator v3): test RMSE
# 5.42 cm at 4 cm against 4.91 cm at 3 cm (experiments/RESULTS.md, "KPConv's grid").
first_grid: 0.04
