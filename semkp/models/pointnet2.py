"""PointNet++ segmentation U-Net (Qi et al. 2017) for per-point keypoint heat.

Encoder: set-abstraction (SA) levels, each farthest point sampling of the level below,
a capped ball query around every sample (one radius, or several with multi-scale
grouping, MSG), a shared MLP over each neighbourhood and a max-pool (`pool="max_mean"`
also concatenates the mean over the ball's distinct points). Decoder: feature
propagation (FP) levels, each interpolating the coarser level's features to the finer
points by inverse-distance weighting of 3 nearest neighbours, concatenating the finer
level's own features (skip link) and a shared MLP. Head: per-point MLP with dropout,
then `out_channels` values through the output activation (sigmoid by default).

Where the time goes. The network itself only gathers rows by index: every sampling and
search lives in `PointNet2Neighbourhoods`, a picklable callable that the DataLoader's
collate runs on CPU workers (fpsample's C++ FPS, scipy KD-trees); `forward(points)` calls
the same code when it is given no neighbourhoods. The PyTorch versions in `sampling.py`
(`search="torch"`) do the same on the points' device, and are there for a GPU without
spare CPU workers; on this project's 2-core CPU they are ~20x slower (benchmarks/), and
on CUDA they are not measured yet, so "cpu" is the default on every device.

Two exact rewrites keep the MLPs cheap (both are the same function as the textbook
layers, only evaluated in a cheaper order):
  * the first SA layer acts on [features_j, (x_j - c)/r]; being linear, it is evaluated
    once per input point and then gathered, instead of once per (centre, neighbour) pair;
  * the first FP layer acts on [interpolated coarse features, skip]; interpolation is
    linear too, so the coarse features are projected before they are interpolated.
Shared MLPs are `nn.Linear` on channels-last rows, which is PointNet++'s 1x1 convolution
(+ BN + ReLU) without the layout transposes; biases in front of a BatchNorm are dropped
because the BatchNorm's mean removes them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import nn

from . import sampling

_ACTIVATIONS = {"sigmoid": torch.sigmoid, "none": None, None: None, "identity": None}


def _as_scales(radius, nsample, mlps):
    """One level's config as a list of (radius, nsample, channels) scales.

    SSG writes a level as `radius: 0.05, nsample: 32, mlp: [32, 32, 64]`; MSG writes
    `radius: [0.025, 0.05], nsample: [16, 32], mlp: [[16, 16, 32], [32, 32, 64]]`.
    """
    if isinstance(radius, (int, float)):
        return [(float(radius), int(nsample), [int(c) for c in mlps])]
    radius, nsample, mlps = list(radius), list(nsample), list(mlps)
    if not (len(radius) == len(nsample) == len(mlps)):
        raise ValueError(f"PointNet2: MSG level needs as many radii, nsamples and mlps, got "
                         f"{len(radius)}, {len(nsample)}, {len(mlps)}")
    return [(float(r), int(k), [int(c) for c in m]) for r, k, m in zip(radius, nsample, mlps)]


@dataclass(frozen=True)
class PointNet2Neighbourhoods:
    """Samplings and neighbourhoods of a PointNet++, computed on CPU (picklable).

    Call it with points (B, n, 3) float32 metres (NumPy); it returns a dict of tensors:
      `sa{l}_idx`       (B, s_l) int64: FPS picks of level l among level l-1's points
                        (level 0 is the input cloud, s_l = min(npoint[l-1], s_{l-1})).
      `sa{l}_group{j}`  (B, s_l, nsample) int64: the ball of scale j around each pick,
                        indices into level l-1's points.
      `fp{l}_idx`       (B, s_{l-1}, 3) int64: 3 nearest level-l points of every level
                        l-1 point; `fp{l}_weight` (B, s_{l-1}, 3) float32 their weights.
    """

    npoint: tuple
    radius: tuple  # per level, a tuple of radii (metres), one per scale
    nsample: tuple  # per level, a tuple of caps, one per scale
    fps: str = "auto"
    workers: int = 1

    def sizes(self, n: int) -> list[int]:
        """Points per level for an n-point input: [n, s_1, ..., s_L]."""
        out = [n]
        for k in self.npoint:
            out.append(min(int(k), out[-1]))
        return out

    def __call__(self, points) -> dict[str, torch.Tensor]:
        pts = np.asarray(points, dtype=np.float32)
        if pts.ndim != 3 or pts.shape[-1] != 3:
            raise ValueError(f"PointNet2Neighbourhoods: points must be (B, n, 3), got {pts.shape}")
        per_cloud = [self._one(p) for p in pts]  # a loop over clouds, not points
        return {key: torch.from_numpy(np.stack([c[key] for c in per_cloud])) for key in per_cloud[0]}

    def _one(self, xyz: np.ndarray) -> dict[str, np.ndarray]:
        out = {}
        sizes = self.sizes(len(xyz))
        for level in range(1, len(sizes)):
            tree = cKDTree(xyz)
            pick = sampling.farthest_point_sample(xyz, sizes[level], method=self.fps)
            centers = xyz[pick]
            out[f"sa{level}_idx"] = pick
            for j, (r, k) in enumerate(zip(self.radius[level - 1], self.nsample[level - 1])):
                out[f"sa{level}_group{j}"] = sampling.ball_query(tree, centers, r, k, self.workers)
            out[f"fp{level}_idx"], out[f"fp{level}_weight"] = sampling.three_nn(xyz, centers, self.workers)
            xyz = centers
        return out

    def torch(self, points: torch.Tensor) -> dict[str, torch.Tensor]:
        """The same dict computed with PyTorch ops on `points`' device ((B, n, 3) metres).

        FPS here is exact (fpsample's bucket variant is not), so the picks can differ from
        `__call__`'s at and above `sampling._BUCKET_FPS_MIN_POINTS` points.
        """
        out = {}
        xyz = points.detach()
        sizes = self.sizes(xyz.shape[1])
        for level in range(1, len(sizes)):
            pick = sampling.farthest_point_sample_torch(xyz, sizes[level])
            centers = sampling.gather(xyz, pick)
            out[f"sa{level}_idx"] = pick
            for j, (r, k) in enumerate(zip(self.radius[level - 1], self.nsample[level - 1])):
                out[f"sa{level}_group{j}"] = sampling.ball_query_torch(xyz, centers, r, k)
            out[f"fp{level}_idx"], out[f"fp{level}_weight"] = sampling.three_nn_torch(xyz, centers)
            xyz = centers
        return out


def _mlp_tail(c_in: int, channels: Sequence[int]) -> nn.Sequential:
    """Linear + BN + ReLU layers after a first layer of width c_in."""
    layers = []
    for c in channels:
        layers += [nn.Linear(c_in, c, bias=False), nn.BatchNorm1d(c), nn.ReLU(inplace=True)]
        c_in = c
    return nn.Sequential(*layers)


_POOLS = ("max", "max_mean")


class _GroupMLP(nn.Module):
    """One scale of a set abstraction: grouped shared MLP and max-pool (`pool="max"`), or
    the max-pool and the mean over the ball's distinct points side by side ("max_mean")."""

    def __init__(self, in_channels: int, radius: float, channels: Sequence[int], pool: str):
        super().__init__()
        self.radius = radius
        self.pool = pool
        c0 = channels[0]
        # Offsets are divided by the radius so every scale sees coordinates of order 1.
        self.lin_xyz = nn.Linear(3, c0, bias=False)
        self.lin_feat = nn.Linear(in_channels, c0, bias=False) if in_channels else None
        self.bn0 = nn.BatchNorm1d(c0)
        self.tail = _mlp_tail(c0, channels[1:])
        self.out_channels = channels[-1] * (2 if pool == "max_mean" else 1)

    def forward(self, xyz, feats, centers, group):
        """xyz (B,N,3) m, feats (B,N,C)|None, centers (B,S,3) m, group (B,S,K) -> (B,S,C_out)."""
        b, s, k = group.shape
        h = self.lin_xyz(xyz / self.radius)
        if self.lin_feat is not None:
            h = h + self.lin_feat(feats)
        h = sampling.gather(h, group) - self.lin_xyz(centers / self.radius).unsqueeze(2)
        h = torch.relu_(self.bn0(h.view(b * s * k, -1)))
        h = self.tail(h)
        h = h.view(b, s, k, -1)
        # max(dim) keeps the argmax for backward (amax spreads gradient over ties, which
        # the padded duplicates create, at the cost of an extra comparison pass).
        top = h.max(2).values
        if self.pool == "max":
            return top
        # Why a mean too: the max over a ball is set by its outermost points in each
        # direction, so a gap inside the ball (a camera's points gone, with points beyond
        # it) leaves it unchanged; the mean weighs where the ball's points are, as
        # KPConv's sum over kernel points does. Padding repeats the nearest index, so it
        # is masked out: the mean is over the ball's distinct points.
        real = torch.ones_like(group, dtype=h.dtype)
        real[..., 1:] = (group[..., 1:] != group[..., :1]).to(h.dtype)
        mean = (h * real.unsqueeze(-1)).sum(2) / real.sum(2, keepdim=True)
        return torch.cat([top, mean], -1)


class _SetAbstraction(nn.Module):
    def __init__(self, in_channels: int, scales, pool: str):
        super().__init__()
        self.branches = nn.ModuleList(_GroupMLP(in_channels, r, ch, pool) for r, _, ch in scales)
        self.out_channels = sum(br.out_channels for br in self.branches)

    def forward(self, xyz, feats, centers, groups):
        outs = [br(xyz, feats, centers, g) for br, g in zip(self.branches, groups)]
        return outs[0] if len(outs) == 1 else torch.cat(outs, -1)


class _FeaturePropagation(nn.Module):
    """Inverse-distance 3-NN interpolation, skip link and shared MLP."""

    def __init__(self, coarse_channels: int, skip_channels: int, channels: Sequence[int]):
        super().__init__()
        c0 = channels[0]
        self.lin_coarse = nn.Linear(coarse_channels, c0, bias=False)
        self.lin_skip = nn.Linear(skip_channels, c0, bias=False) if skip_channels else None
        self.bn0 = nn.BatchNorm1d(c0)
        self.tail = _mlp_tail(c0, channels[1:])
        self.out_channels = channels[-1]

    def forward(self, coarse, idx, weight, skip):
        """coarse (B,S,C), idx/weight (B,N,3), skip (B,N,Cs)|None -> (B,N,C_out)."""
        b, n, _ = idx.shape
        proj = self.lin_coarse(coarse)
        w = weight.to(proj.dtype).unsqueeze(-1)
        # Three gathers and fused multiply-adds: 2-4x faster forward + backward on CPU than
        # one (B, N, 3, c0) gather reduced by a batched 1x3 @ 3xc0 matmul.
        h = sampling.gather(proj, idx[..., 0]) * w[:, :, 0]
        h = torch.addcmul(h, sampling.gather(proj, idx[..., 1]), w[:, :, 1])
        h = torch.addcmul(h, sampling.gather(proj, idx[..., 2]), w[:, :, 2])
        if self.lin_skip is not None:
            h = h + self.lin_skip(skip)
        h = torch.relu_(self.bn0(h.reshape(b * n, -1)))
        return self.tail(h).view(b, n, -1)


class _Dropout(nn.Module):
    """Dropout with an 8-bit random mask: half the cost of `nn.Dropout` on CPU.

    The drop probability is rounded to a multiple of 1/256 (0.5 is exact); the kept
    values are scaled by the inverse of the realised keep probability, as usual.
    """

    def __init__(self, p: float):
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"PointNet2: dropout must be in [0, 1), got {p}")
        self.threshold = int(round(p * 256))

    def forward(self, x):
        if not self.training or self.threshold == 0:
            return x
        keep = torch.randint(0, 256, x.shape, dtype=torch.uint8, device=x.device) >= self.threshold
        return x * keep * (256.0 / (256 - self.threshold))


class PointNet2(nn.Module):
    """PointNet++ encoder-decoder: (B, n, 3) points in metres -> (B, n, out_channels).

    Args:
        out_channels: m, values per point (one heat channel per keypoint).
        npoint: FPS samples per SA level (capped at the level below's size).
        radius, nsample, sa_mlps: per SA level; a number/flat list for single-scale
            grouping, lists of them for multi-scale grouping (see `_as_scales`). Radii in
            metres.
        fp_mlps: per FP level, deepest first (the last one ends at the input points).
        head: hidden widths of the per-point head. dropout: before its last layer.
        width: multiplier on every hidden width (SA, FP, head), rounded, at least 1.
        output_activation: "sigmoid" (targets are RBFs in [0, 1]) or "none" (the name
            KPConvNet uses too; checkpoints written before 2026-12-17 say `activation`).
        xyz_features: also feed absolute coordinates as input features (level 0), for
            data whose frame is fixed; off by default: on bare coordinates PointNet++ sees
            only offsets within each ball, so the heat does not depend on where the
            animal stands in the rig.
        pool: how a set abstraction pools its ball: "max" (PointNet++'s) or "max_mean"
            (the max and the mean over the ball's distinct points, concatenated: twice
            the channels out of every level; the mean sees gaps inside a ball).
        fps: "auto" | "bucket" | "exact" (`sampling.farthest_point_sample`).
        search: where forward computes missing neighbourhoods: "cpu" (the collate's
            fpsample/scipy code, the default on every device) or "torch" (on the points'
            device).
        workers: KD-tree query threads for the CPU path (1 suits DataLoader workers).

    Every argument is required: the values are conf/backbone/pointnet2.yaml's (with a
    preset's sizes); `semkp.models.build_backbone("pointnet2", **overrides)` reads them.
    """

    def __init__(
        self,
        *,
        out_channels: int,
        npoint: Sequence[int],
        radius: Sequence,
        nsample: Sequence,
        sa_mlps: Sequence,
        fp_mlps: Sequence,
        head: Sequence[int],
        dropout: float,
        width: float,
        output_activation: str | None,
        xyz_features: bool,
        pool: str,
        fps: str,
        search: str,
        workers: int,
    ):
        super().__init__()
        levels = len(npoint)
        if not (len(radius) == len(nsample) == len(sa_mlps) == len(fp_mlps) == levels):
            raise ValueError(f"PointNet2: npoint, radius, nsample, sa_mlps and fp_mlps need one "
                             f"entry per level ({levels}), got {len(radius)}, {len(nsample)}, "
                             f"{len(sa_mlps)}, {len(fp_mlps)}")
        if output_activation not in _ACTIVATIONS:
            raise ValueError(f"PointNet2: output_activation must be sigmoid or none, got "
                             f"{output_activation!r}")
        if pool not in _POOLS:
            raise ValueError(f"PointNet2: pool must be one of {', '.join(_POOLS)}, got {pool!r}")
        if search not in ("cpu", "torch"):
            raise ValueError(f"PointNet2: search must be cpu or torch, got {search!r}")

        def wide(channels):
            return [max(1, int(round(c * width))) for c in channels]

        scales = [_as_scales(r, k, m) for r, k, m in zip(radius, nsample, sa_mlps)]
        self.neighbourhoods = PointNet2Neighbourhoods(
            npoint=tuple(int(k) for k in npoint),
            radius=tuple(tuple(r for r, _, _ in lv) for lv in scales),
            nsample=tuple(tuple(k for _, k, _ in lv) for lv in scales),
            fps=fps, workers=workers)
        self.search = search
        self.xyz_features = xyz_features
        self.output_activation = output_activation

        channels = [3 if xyz_features else 0]
        self.sa = nn.ModuleList()
        for lv in scales:
            sa = _SetAbstraction(channels[-1], [(r, k, wide(m)) for r, k, m in lv], pool)
            self.sa.append(sa)
            channels.append(sa.out_channels)
        self.fp = nn.ModuleList()
        coarse = channels[-1]
        for level, mlp in zip(range(levels, 0, -1), fp_mlps):  # deepest first
            fp = _FeaturePropagation(coarse, channels[level - 1], wide(mlp))
            self.fp.append(fp)
            coarse = fp.out_channels
        hidden = wide(head)
        self.head = nn.Sequential(_mlp_tail(coarse, hidden), _Dropout(dropout),
                                  nn.Linear(hidden[-1] if hidden else coarse, out_channels))
        self.out_channels = out_channels

    # -- what fine-tuning needs to know (semkp.finetune: init_from=, freeze=)
    #: Constructor arguments that change no weight and not what the weights compute
    def min_points(self, n_points: int) -> int:
        """Fewest input points this network takes: its first sampling level (FPS picks
        npoint[0] centres from the input). n_points, the training scans' size, is unused."""
        return int(self.neighbourhoods.npoint[0])

    #: (training regularisation and how neighbourhoods are searched): a checkpoint's
    #: weights may go into a network that differs from theirs only in these.
    WEIGHT_NEUTRAL_ARGS = ("out_channels", "dropout", "fps", "search", "workers")
    #: The layer whose outputs are the keypoints: another keypoint schema starts it anew.
    OUTPUT_LAYER = "head.2"

    def parts(self) -> dict[str, list[nn.Module]]:
        """The parts `freeze=` names. encoder: the set-abstraction levels (sampling,
        grouping and their MLPs: the features of every scale); decoder: the feature
        propagation levels; head: the per-point MLP and the output layer."""
        return {"encoder": list(self.sa), "decoder": list(self.fp), "head": [self.head]}

    def make_precompute(self) -> PointNet2Neighbourhoods:
        """The picklable `f(points (B, n, 3) float32 ndarray) -> dict[str, Tensor]` for collate."""
        return self.neighbourhoods

    def compute_neighbourhoods(self, points: torch.Tensor) -> dict[str, torch.Tensor]:
        """Neighbourhoods of (B, n, 3) points, on their device, by the configured `search`."""
        if self.search == "torch":
            return self.neighbourhoods.torch(points)
        nbrs = self.neighbourhoods(points.detach().to("cpu", torch.float32).numpy())
        return {k: v.to(points.device, non_blocking=True) for k, v in nbrs.items()}

    def forward(self, points: torch.Tensor, nbrs: dict | None = None) -> torch.Tensor:
        """Heat per point: points (B, n, 3) metres -> (B, n, out_channels).

        `nbrs` is `make_precompute()(points)` (from the collate) or None to compute it here.
        """
        if points.dim() != 3 or points.shape[-1] != 3:
            raise ValueError(f"PointNet2: points must be (B, n, 3), got {tuple(points.shape)}")
        if nbrs is None:
            nbrs = self.compute_neighbourhoods(points)
        b, n, _ = points.shape
        if tuple(nbrs["fp1_idx"].shape[:2]) != (b, n):
            raise ValueError(f"PointNet2: neighbourhoods are for {tuple(nbrs['fp1_idx'].shape[:2])} "
                             f"(batch, points), the points are {(b, n)}")
        xyz, feats = [points], [points if self.xyz_features else None]
        for level, sa in enumerate(self.sa, start=1):
            centers = sampling.gather(xyz[-1], nbrs[f"sa{level}_idx"])
            groups = [nbrs[f"sa{level}_group{j}"] for j in range(len(sa.branches))]
            feats.append(sa(xyz[-1], feats[-1], centers, groups))
            xyz.append(centers)
        h = feats[-1]
        for level, fp in zip(range(len(self.sa), 0, -1), self.fp):
            h = fp(h, nbrs[f"fp{level}_idx"], nbrs[f"fp{level}_weight"], feats[level - 1])
        h = self.head(h.reshape(b * n, -1)).view(b, n, -1)
        act = _ACTIVATIONS[self.output_activation]
        return h if act is None else act(h)
