# @package backbone
# KPConv for preset=cpu: conf/backbone/kpconv.yaml as it is (its sizes are the CPU ones:
# a 3 cm first grid, 32 first-layer features). An explicit file, so a backbone without
# one fails at compose time.
