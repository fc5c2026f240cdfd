# @package backbone
# KPConv for the CPU preset: a 3 cm first grid and 32 first-layer features.
first_features: 32
first_grid: 0.03
