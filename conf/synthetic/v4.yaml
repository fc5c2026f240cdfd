# Generator v4 as it was the default from 2026-12-19 to 2026-12-21: the default of today
# with the neck pitched -30..+40 degrees (today -40..+40). The transfer benchmark's
# collections in experiments/transfer/v4/ are drawn around it
# (`python -m semkp.transfer preset=v4 ...`), so models of both defaults are scored on
# the same scans. `python -m semkp.train synthetic@data.source.generator=v4` retrains
# on v4's data (the same data set as then: digest 71a84766e17cedb6).
defaults:
  - default
  - _self_

version: 4
animal:
  neck_base_arc: 0.0      # v4's neck: pivoting about its root (the default's bends at its base since v5)

posture:
  neck_pitch: 35.0
  neck_pitch_center: 5.0
