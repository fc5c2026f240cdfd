# @package backbone
# KPConv for preset=paper: 64 first-layer features (KPConv's own 128 costs ~4x the
# compute, benchmarks/bench_kpconv.py) on a 2 cm first grid (20000-point cattle scans are
# ~7 mm apart).
first_features: 64
first_grid: 0.02
