# Today's default with the legs of one walk (posture.gait_coupling 1: the lateral
# sequence, each pair of legs in antiphase) instead of four swings drawn on their own.
# On the v4 default of 2026-12-21 (v4_neck40), the data set of its 3-seed test. A candidate default (2026-12-22, not adopted): with it the herd's shape model tells a
# leg base stretched by 24 cm (the bundled model's failure on a real scan) from a real
# animal (experiments/shape_decoder/stretched_legs.md).
# `python -m semkp.train synthetic@data.source.generator=walk`.
defaults:
  - v4_neck40
  - _self_

posture:
  gait_coupling: 1.0
