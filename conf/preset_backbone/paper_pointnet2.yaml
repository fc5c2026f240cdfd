# @package backbone
# PointNet++ for preset=paper: the standard single-scale-grouping segmentation model.
# Widths are the standard SSG segmentation model's (yanx27/Pointnet_Pointnet2_pytorch,
# ~0.96 M parameters at width 1). Radii are metres, for a ~2 m animal (median spacing
# 6.6 mm at 20000 points, 10.5 mm at 8192; ~3.5 m^2 of scanned surface):
#   level  centres  centre spacing  radius  distinct points per ball (8192 / 20000 input)
#   1      2048     ~41 mm          0.07    28 / 32 (cap; ~60 inside, nearest 32 kept)
#   2       512     ~83 mm          0.14    30 (level-1 centres are FPS-even: any n)
#   3       128     ~165 mm         0.28    30
#   4        32     ~330 mm         0.56    27; receptive field 0.07+0.14+0.28+0.56 ~ 1 m
# (counts measured on benchmarks/bench_pointnet2.py's toy animal). Each radius is ~1.7x
# its level's centre spacing, so balls overlap and cover the surface (as 0.1 m at 1024
# centres does in the ScanNet setting), and a ball holds about nsample distinct points:
# with 0.05/0.1/0.2/0.4 half of every ball was padding, i.e. compute spent on duplicates.
# The cap (nearest nsample inside the radius) binds only on level 1 of dense inputs.
# Cheaper, coarser alternative (the ScanNet/torch-points3d setting: about half the
# train-step time, each level-1 ball capped at the nearest 32 of ~70-180 points):
#   npoint: [1024, 256, 64, 16]  radius: [0.1, 0.2, 0.4, 0.8]
# Multi-scale grouping: give a level lists, one entry per scale, e.g.
#   radius:  [[0.035, 0.07], [0.07, 0.14], [0.14, 0.28], [0.28, 0.56]]
#   nsample: [[16, 32], [16, 32], [16, 32], [16, 32]]
#   sa_mlps: [[[16, 16, 32], [32, 32, 64]], [[64, 64, 128], [64, 96, 128]],
#             [[128, 196, 256], [128, 196, 256]], [[256, 256, 512], [256, 384, 512]]]
npoint: [2048, 512, 128, 32]
radius: [0.07, 0.14, 0.28, 0.56]
width: 1.0
