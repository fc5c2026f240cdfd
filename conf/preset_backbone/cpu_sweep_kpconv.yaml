# @package backbone
# KPConv for preset=cpu_sweep: the same network as preset=cpu.
defaults:
  - cpu_kpconv
  - _self_
