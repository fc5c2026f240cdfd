# @package backbone
# PointNet++ for the CPU preset: the coarser torch-points3d/ScanNet layout and half the
# widths (about 4x less compute than the SSG default; measured in README).
npoint: [1024, 256, 64, 16]
radius: [0.1, 0.2, 0.4, 0.8]
width: 0.5
