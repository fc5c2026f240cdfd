"""KPConv U-Net (Thomas et al., ICCV 2019) in pure PyTorch, for per-point heat regression.

The architecture follows KPConv-PyTorch's KPFCNN for segmentation:

    level 0 (grid g):      simple KPConv (in -> w/2), `blocks[0]` ResNet bottlenecks -> w
    level l (grid g 2^l):  strided bottleneck from level l-1 (or max pool), then
                           `blocks[l]` bottlenecks, width w 2^l
    decoder:               nearest upsampling l+1 -> l, concat the level-l skip, unary
    head:                  unary w -> w (no BN), linear w -> m, output activation;
                           nearest upsampling level 0 -> every input point

Points are packed: the B clouds of a level are stacked into (N_l, 3) (sizes differ after
grid subsampling) and neighbourhoods index into that stack, padded with the shadow index
N_l, which points at an appended zero feature and a far-away point (zero influence).
Neighbourhoods come from `semkp.models.kpconv_ops.KPConvNeighbourhoods` (DataLoader workers);
forward computes them itself when `nbrs` is None.

Cost notes (CPU, 20000-point scan): the kernel convolution never builds the
(N, K, 15, C) tensor. It gathers (N, K, C) neighbour features, contracts them with the
(N, 15, K) influences in one batched matmul to (N, 15, C), and applies all 15 weight
matrices as one (N, 15 C) x (15 C, O) matmul. Rigid influences need no gradient, so
autograd keeps only the influences and the (N, 15 C) product.

The convolution itself (`KPConv`, `_Neighbourhood` and the chunked autograd kernels
`_Aggregate` and `_MaxPool`) is in `semkp.models.kpconv_conv`; this module holds the
blocks built from it and `KPConvNet`, and re-exports those names.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

# _Aggregate, _MaxPool and _CHUNK are re-exported for callers (tests) that import them
# from here; _row_chunks reads semkp.models.kpconv_conv._CHUNK.
from semkp.models.kpconv_conv import _CHUNK, KPConv, _Aggregate, _max_pool, _MaxPool, _Neighbourhood
from semkp.models.kpconv_ops import KPConvNeighbourhoods, kernel_points, random_rotation

__all__ = ["KPConv", "KPConvNet"]

DEFAULT_MAX_NEIGHBORS = (32, 36, 40, 40, 40)


def _activation(name: str | None) -> nn.Module:
    if name in (None, "none", "identity"):
        return nn.Identity()
    table = {"sigmoid": nn.Sigmoid, "relu": nn.ReLU, "softplus": nn.Softplus, "tanh": nn.Tanh}
    if name not in table:
        raise ValueError(f"output_activation must be one of {sorted(table)} or 'none', got {name!r}")
    return table[name]()


# --------------------------------------------------------------------------- blocks
class Unary(nn.Module):
    """Shared linear layer (N, in) -> (N, out), optional BN and LeakyReLU(0.1)."""

    def __init__(self, cin: int, cout: int, bn: bool = True, relu: bool = True, bn_momentum: float = 0.1):
        super().__init__()
        self.lin = nn.Linear(cin, cout, bias=not bn)
        self.bn = nn.BatchNorm1d(cout, momentum=bn_momentum) if bn else None
        self.relu = relu

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.lin(x)
        if self.bn is not None:
            x = self.bn(x)
        return F.leaky_relu(x, 0.1) if self.relu else x


class _Level:
    """One pyramid level in a forward: its points (N_l, 3), the conv neighbourhood
    (level l in level l), the pool neighbourhood (level l+1 in level l, None at the
    coarsest) and the nearest-upsampling index (N_l,) into level l+1."""

    __slots__ = ("points", "conv", "pool", "upsamples")

    def __init__(self, points, conv, pool=None, upsamples=None):
        self.points, self.conv, self.pool, self.upsamples = points, conv, pool, upsamples


class SimpleBlock(nn.Module):
    """KPConv + BN + LeakyReLU at level 0 (KPConv's 'simple')."""

    def __init__(self, cin, cout, conv_kw, bn_momentum):
        super().__init__()
        self.conv = KPConv(cin, cout, **conv_kw)
        self.bn = nn.BatchNorm1d(cout, momentum=bn_momentum)

    def forward(self, x, level: _Level):
        x = self.conv(level.conv, x)
        return F.leaky_relu(self.bn(x), 0.1)


class BottleneckBlock(nn.Module):
    """KPConv's 'resnetb' (and 'resnetb_strided' when `strided`).

    unary in -> out/4, KPConv out/4 -> out/4 (+BN, LeakyReLU), unary out/4 -> out (no
    ReLU), plus a shortcut (max-pooled when strided, unary when widths differ); sum,
    LeakyReLU. Strided: queries are the next level's points, supports this level's,
    neighbours the pools.
    """

    def __init__(self, cin, cout, conv_kw, bn_momentum, strided=False):
        super().__init__()
        mid = max(cout // 4, 1)
        self.strided = strided
        self.unary1 = Unary(cin, mid, bn_momentum=bn_momentum) if cin != mid else nn.Identity()
        self.conv = KPConv(mid, mid, **conv_kw)
        self.bn = nn.BatchNorm1d(mid, momentum=bn_momentum)
        self.unary2 = Unary(mid, cout, relu=False, bn_momentum=bn_momentum)
        self.shortcut = (
            Unary(cin, cout, relu=False, bn_momentum=bn_momentum) if cin != cout else nn.Identity()
        )

    def forward(self, x, level: _Level):
        nb = level.pool if self.strided else level.conv
        h = self.unary1(x)
        h = F.leaky_relu(self.bn(self.conv(nb, h)), 0.1)
        h = self.unary2(h)
        sc = _max_pool(x, nb.idx) if self.strided else x
        return F.leaky_relu(h + self.shortcut(sc), 0.1)


# --------------------------------------------------------------------------- network
class KPConvNet(nn.Module):
    """KPConv encoder-decoder mapping (B, n, 3) points to (B, n, m) per-point heat.

    Args:
        out_channels: m, the number of keypoints.
        first_features: width w of level 0 (KPConv: 128; doubles per level).
        num_levels: pyramid levels L (KPConv: 5).
        blocks: bottleneck blocks per level after its first block (None: KPConv's
            1, 2, ..., 2, 1).
        first_grid: level-0 cell side, metres (2 cm suits 20000-point cattle scans).
        conv_radius: neighbourhood radius in cells (KPConv: 2.5).
        kp_extent: kernel point influence in cells (KPConv: 1.2).
        num_kernel_points: 15 in KPConv.
        max_neighbors: neighbour cap per level (int or L ints; None: 32, 36, 40, 40, ...);
            beyond it the nearest are kept. The defaults sit at about the 99th
            percentile of the counts on a cattle-sized surface at 2 cm.
        down: "strided" (strided bottleneck KPConv) or "maxpool" (parameter-free).
        deformable: deformable KPConvs in the bottlenecks of levels >= deform_from_level;
            `regularizer()` returns KPConv's fitting + repulsion loss of the last forward.
        in_features: "ones" (KPConv's constant input) or "ones_xyz" (plus level-0
            coordinates centred on each cloud's mean, metres).
        output_activation: "sigmoid" (the paper), "none", "relu", "softplus", "tanh".
        bn_momentum: BatchNorm momentum (PyTorch convention; KPConv used 0.02 for long
            runs, 0.1 keeps eval statistics current in short CPU runs).
        kernel_seed: seed of the kernel fit and of the kernel rotations.
        kernel_rotation: "level" (one random rotation per level and neighbourhood, so
            convs sharing a neighbourhood share influences) or "layer" (KPConv's).
        kernel_cache_dir: where the fitted disposition is cached (None: default cache).
        workers: scipy threads for neighbourhoods computed in forward / precompute.

    Every argument is required: the values are conf/backbone/kpconv.yaml's (with a
    preset's sizes); `semkp.models.build_backbone("kpconv", **overrides)` reads them.
    blocks / max_neighbors None mean KPConv's 1, 2, ..., 2, 1 and DEFAULT_MAX_NEIGHBORS.
    """

    def __init__(
        self,
        *,
        out_channels: int,
        first_features: int,
        num_levels: int,
        blocks: list[int] | tuple[int, ...] | None,
        first_grid: float,
        conv_radius: float,
        kp_extent: float,
        num_kernel_points: int,
        max_neighbors: int | list[int] | tuple[int, ...] | None,
        down: str,
        deformable: bool,
        deform_from_level: int,
        in_features: str,
        output_activation: str | None,
        bn_momentum: float,
        kernel_seed: int,
        kernel_rotation: str,
        kernel_cache_dir: str | None,
        workers: int,
    ):
        super().__init__()
        if blocks is None:  # KPConv's KPFCNN at 5 levels: 1, 2, 2, 2, 1
            blocks = [1] + [2] * max(num_levels - 2, 0) + [1] * (num_levels > 1)
        if max_neighbors is None:
            max_neighbors = list(DEFAULT_MAX_NEIGHBORS[:num_levels])
            max_neighbors += [DEFAULT_MAX_NEIGHBORS[-1]] * (num_levels - len(max_neighbors))
        blocks = [int(b) for b in blocks]
        if len(blocks) != num_levels:
            raise ValueError(f"blocks needs {num_levels} values (one per level), got {blocks}")
        if down not in ("strided", "maxpool"):
            raise ValueError(f"down must be 'strided' or 'maxpool', got {down!r}")
        if in_features not in ("ones", "ones_xyz"):
            raise ValueError(f"in_features must be 'ones' or 'ones_xyz', got {in_features!r}")
        self.out_channels = out_channels
        self.num_levels = num_levels
        self.in_features = in_features
        self._precompute = KPConvNeighbourhoods(first_grid, num_levels, conv_radius, max_neighbors, workers)
        base = kernel_points(num_kernel_points, "center", seed=kernel_seed, cache_dir=kernel_cache_dir)
        grids = self._precompute.grids()
        if kernel_rotation not in ("level", "layer"):
            raise ValueError(f"kernel_rotation must be 'level' or 'layer', got {kernel_rotation!r}")
        n_conv = [0]

        def conv_kw(level: int, kind: str, deform: bool = False) -> dict:
            # KPConv rotates the disposition randomly per layer so stacked layers sample
            # the neighbourhood in different directions. "level" draws one rotation per
            # (level, conv|pool) instead: the convs sharing a neighbourhood then share
            # their influences, computed once per forward (about 10 % of a train step).
            n_conv[0] += 1
            key = (level, kind) if kernel_rotation == "level" else ("layer", n_conv[0])
            tag = level * 2 + (kind == "pool") if kernel_rotation == "level" else 1000 + n_conv[0]
            rot = random_rotation(kernel_seed * 100003 + tag)
            return dict(
                radius=conv_radius * grids[level],
                extent=kp_extent * grids[level],
                kernel=base @ rot.T,
                deformable=deform,
                kernel_key=None if deform else key,
            )

        def deform(level: int) -> bool:
            return deformable and level >= deform_from_level

        w = [first_features * 2**l for l in range(num_levels)]
        cin = 1 + (3 if in_features == "ones_xyz" else 0)
        self.encoder = nn.ModuleList()
        enc_out = []  # width leaving each encoder level (its skip link)
        for l in range(num_levels):
            stage = nn.ModuleList()
            if l == 0:
                c = max(w[0] // 2, 1)  # KPConv's 'simple' gives half the level width
                stage.append(SimpleBlock(cin, c, conv_kw(0, "conv"), bn_momentum))
            elif down == "strided":
                # Strided conv at the finer level's radius (KPConv's pools_l); maxpool is
                # parameter-free and applied in forward.
                stage.append(BottleneckBlock(c, c, conv_kw(l - 1, "pool"), bn_momentum, strided=True))
            for _ in range(blocks[l]):
                stage.append(BottleneckBlock(c, w[l], conv_kw(l, "conv", deform(l)), bn_momentum))
                c = w[l]
            self.encoder.append(stage)
            enc_out.append(c)
        self.down = down

        self.decoder = nn.ModuleList()
        for l in range(num_levels - 2, -1, -1):
            self.decoder.append(Unary(c + enc_out[l], w[l], bn_momentum=bn_momentum))
            c = w[l]
        self.head = nn.Sequential(Unary(c, w[0], bn=False), nn.Linear(w[0], out_channels))
        self.activation = _activation(output_activation)

    # ------------------------------------------------------------------ API
    # What fine-tuning needs to know (semkp.finetune: init_from=, freeze=).
    #: Constructor arguments that change no weight and not what the weights compute
    #: (BatchNorm's running-average speed, where kernels are cached, search threads).
    WEIGHT_NEUTRAL_ARGS = ("out_channels", "bn_momentum", "kernel_cache_dir", "workers")
    #: The layer whose outputs are the keypoints: another keypoint schema starts it anew.
    OUTPUT_LAYER = "head.1"

    def parts(self) -> dict[str, list[nn.Module]]:
        """The parts `freeze=` names. encoder: every level's KPConv blocks (the simple
        block, the strided and the bottleneck blocks); decoder: the unary layers after
        each upsampling; head: the last unary and the output layer."""
        return {"encoder": list(self.encoder), "decoder": list(self.decoder), "head": [self.head]}

    def make_precompute(self) -> KPConvNeighbourhoods:
        """Picklable `f(points np (B, n, 3) float32) -> dict[str, Tensor]` (CPU)."""
        return self._precompute

    def regularizer(self) -> torch.Tensor:
        """Sum of the deformable convolutions' losses from the last forward (0 if rigid)."""
        terms = [
            m.last_regularizer
            for m in self.modules()
            if isinstance(m, KPConv) and m.last_regularizer is not None
        ]
        if not terms:
            return self.head[1].weight.new_zeros(())
        return torch.stack(terms).sum()

    def min_points(self, n_points: int) -> int:
        """Fewest input points this network is meant for: a tenth of the training scans'
        n_points. Grid subsampling takes any cloud, but one far sparser than training
        fills the kernels' neighbourhoods with too few points to mean anything."""
        return max(1, int(n_points) // 10)

    def forward(self, points: torch.Tensor, nbrs: dict | None = None) -> torch.Tensor:
        """points (B, n, 3) metres; nbrs from `make_precompute()` on the same points (or
        None: computed here on CPU). Returns (B, n, out_channels) after the activation."""
        bsz, n, _ = points.shape
        dev = points.device
        if nbrs is None:
            nbrs = self._precompute(points.detach().cpu().float().numpy())
        L = self.num_levels
        if nbrs["input_upsample"].shape[0] != bsz * n:
            raise ValueError(
                f"nbrs were computed for {nbrs['input_upsample'].shape[0]} points, "
                f"the batch has {bsz} x {n}: run make_precompute() on these points"
            )

        def get(key):
            return nbrs[key].to(dev, non_blocking=True)

        pts = [get(f"points_{l}").to(points.dtype) for l in range(L)]
        levels = []
        for l in range(L):
            conv = _Neighbourhood(pts[l], pts[l], get(f"neighbors_{l}"))
            pool = _Neighbourhood(pts[l + 1], pts[l], get(f"pools_{l}")) if l + 1 < L else None
            up = get(f"upsamples_{l}") if l + 1 < L else None
            levels.append(_Level(pts[l], conv, pool, up))
        p0 = levels[0].points
        x = p0.new_ones((p0.shape[0], 1))
        if self.in_features == "ones_xyz":
            b0 = get("batch_0")
            mean = torch.zeros(bsz, 3, device=dev, dtype=p0.dtype).index_add_(0, b0, p0)
            mean = mean / torch.bincount(b0, minlength=bsz).clamp_min(1).unsqueeze(1).to(p0.dtype)
            x = torch.cat([x, p0 - mean[b0]], 1)

        skips = []
        for l, stage in enumerate(self.encoder):
            start = 0
            if l > 0:
                if self.down == "maxpool":
                    x = _max_pool(x, levels[l - 1].pool.idx)
                else:
                    x = stage[0](x, levels[l - 1])
                    start = 1
            for block in list(stage)[start:]:
                x = block(x, levels[l])
            skips.append(x)

        for i, l in enumerate(range(L - 2, -1, -1)):
            x = x.index_select(0, levels[l].upsamples)  # nearest upsampling l+1 -> l
            x = self.decoder[i](torch.cat([x, skips[l]], 1))

        # The head is pointwise without BN, so running it on level 0 and then copying to
        # the input points equals running it on every input point, for less work.
        y = self.head(x).index_select(0, get("input_upsample"))
        return self.activation(y.view(bsz, n, self.out_channels))
