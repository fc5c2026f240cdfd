# @package backbone
# PointNet++ for preset=cpu_sweep: the same network as preset=cpu.
defaults:
  - cpu_pointnet2
  - _self_
