# Today's default (generator v5) with the legs of one walk: posture.gait_coupling 1, the
# lateral sequence of a walking animal, each pair of legs in antiphase, instead of four
# swings drawn on their own (which draws both fore legs forward at once, a posture no
# walking animal takes). The herd of the thirty-seventh test (experiments/lookalike/).
# `python -m semkp.train synthetic@data.source.generator=walk_v5`,
# `python -m semkp.synthesize synthetic=walk_v5`.
defaults:
  - default
  - _self_

posture:
  gait_coupling: 1.0
