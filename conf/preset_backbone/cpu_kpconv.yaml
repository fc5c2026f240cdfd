# @package _global_
# KPConv for preset=cpu: conf/backbone/kpconv.yaml as it is (its sizes are the CPU ones:
# a 3 cm first grid, 32 first-layer features). An explicit file, so a backbone without
# one fails at compose time.
# Its recipe reads the heats with the two heat fits blended (docs/shape.md; the share
# chosen on validation), beside the occlusion augmentation that conf/backbone/kpconv.yaml
# sets: adopted together by the twenty-second pre-registered test (experiments/RESULTS.md).
# model.shape_fit_peak= overrides it.
model:
  shape_fit_peak: blend
