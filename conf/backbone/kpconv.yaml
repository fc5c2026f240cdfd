# KPConv U-Net (Thomas et al. 2019), rigid kernels; see semkp/models/kpconv.py.
# Its recipe trains with the occlusion augmentation (aug=all_occlusion; aug= overrides it):
# the twenty-second pre-registered test adopted it with conf/preset_backbone/cpu_kpconv.yaml's
# heat fit (experiments/RESULTS.md). preset=paper and preset=cpu_sweep set the paper's aug=all back.
defaults:
  - override /aug@_global_.aug: all_occlusion
  - _self_
# Widths double per level from first_features; grids double from first_grid (metres).
_target_: semkp.models.kpconv.KPConvNet
out_channels: 6
first_features: 32          # CPU size (make train); preset=paper: 64 (KPConv's 128 costs ~4x that)
num_levels: 5
blocks: [1, 2, 2, 2, 1]     # bottlenecks per level after its first block (KPConv's KPFCNN)
first_grid: 0.03            # 3 cm (preset=paper: 2 cm; 20000-point cattle scans are ~7 mm apart)
conv_radius: 2.5            # neighbourhood radius, in cells of the level
kp_extent: 1.2              # kernel point influence, in cells
num_kernel_points: 15
max_neighbors: [32, 36, 40, 40, 40]   # cap per level (nearest kept); ~99th percentile on a cattle-sized surface
down: strided               # strided | maxpool
deformable: false
deform_from_level: 2
in_features: ones           # ones (KPConv) | ones_xyz
output_activation: sigmoid  # the paper; none | relu | softplus | tanh
bn_momentum: 0.1
kernel_seed: 0
kernel_rotation: level      # level (shared influences, faster) | layer (KPConv's)
kernel_cache_dir: null      # null: $SEMKP_CACHE_DIR/kernels or ~/.cache/semkp/kernels
workers: 1                  # scipy threads per neighbourhood call (DataLoader workers run in parallel)
