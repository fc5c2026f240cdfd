# @package _global_
# The CPU default (`make train`): sized for a 2-core machine without a GPU, ~15 min of
# training on the 274 + 136-scan synthetic default (docs/measured.md).
# Its values are the group files' own (optim/adam.yaml, data/_base.yaml: batch 4 and 8192
# points per training scan, trainer/default.yaml: 40 epochs, the backbone files' sizes),
# so this file sets nothing; preset=paper and preset=cpu_sweep say what they change.
# AdamW, not the paper's SGD: SGD at batch 4 learns too slowly (docs/training.md, "Presets").
