# The default from 2026-12-21 to 2026-12-22 (generator v4 with the neck pitched -40..+40):
# the neck pivots about its root inside the trunk and its keypoint rides 0.35 m along it
# (the data set of the bundled model of 2026-12-21, digest 270d16d5d260ffea).
# `python -m semkp.train synthetic@data.source.generator=v4_neck40`.
defaults:
  - default
  - _self_

version: 4
animal:
  neck_base_arc: 0.0
