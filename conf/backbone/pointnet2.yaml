# PointNet++ segmentation U-Net (semkp/models/pointnet2.py), single-scale grouping.
# These are the CPU sizes `make train` runs: the coarser ScanNet/torch-points3d layout
# (npoint 1024/256/64/16, radius 0.1..0.8 m) at half the widths, about 4x less compute
# than the standard SSG segmentation model. preset=paper swaps in the full model
# (conf/preset_backbone/paper_pointnet2.yaml, which also says why its radii are what
# they are).
_target_: semkp.models.PointNet2
out_channels: 6            # m keypoints (the lead wires this to the keypoint schema)
npoint: [1024, 256, 64, 16]   # CPU sizes (make train); preset=paper: preset_backbone/paper_pointnet2.yaml
radius: [0.1, 0.2, 0.4, 0.8]
nsample: [32, 32, 32, 32]
sa_mlps: [[32, 32, 64], [64, 64, 128], [128, 128, 256], [256, 256, 512]]
fp_mlps: [[256, 256], [256, 256], [256, 128], [128, 128, 128]]   # deepest level first
head: [128]
dropout: 0.5
width: 0.5                 # multiplies every hidden width (preset=paper: 1.0)
output_activation: sigmoid # sigmoid | none
xyz_features: false        # absolute coordinates as input features too
pool: max                  # max (PointNet++'s) | max_mean (also the mean over each ball: sees gaps inside it)
fps: auto                  # auto (bucket FPS from 1024 points up, exact below) | bucket | exact
search: cpu                # forward's own search when no nbrs come: cpu (fpsample/scipy) | torch
workers: 1                 # KD-tree threads (1 in DataLoader workers)
