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
Neighbourhoods come from `semkp.models.kpconv_ops.KPConvPrecompute` (DataLoader workers);
forward computes them itself when `nbrs` is None.

Cost notes (CPU, 20000-point scan): the kernel convolution never builds the
(N, K, 15, C) tensor. It gathers (N, K, C) neighbour features, contracts them with the
(N, 15, K) influences in one batched matmul to (N, 15, C), and applies all 15 weight
matrices as one (N, 15 C) x (15 C, O) matmul. Rigid influences need no gradient, so
autograd keeps only the influences and the (N, 15 C) product.
"""
from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from semkp.models.kpconv_ops import KPConvPrecompute, kernel_points, random_rotation

__all__ = ["KPConv", "KPConvNet"]

_FAR = 1e6  # metres: the shadow point's coordinate; its linear influence is exactly 0
DEFAULT_MAX_NEIGHBORS = (32, 36, 40, 40, 40)


def _activation(name: str | None) -> nn.Module:
    if name in (None, "none", "identity"):
        return nn.Identity()
    table = {"sigmoid": nn.Sigmoid, "relu": nn.ReLU, "softplus": nn.Softplus, "tanh": nn.Tanh}
    if name not in table:
        raise ValueError(f"output_activation must be one of {sorted(table)} or 'none', got {name!r}")
    return table[name]()


# --------------------------------------------------------------------------- kernels
# Gathered neighbour features (N, K, C) are the largest tensors of the network (45 MB at
# level 0 of a 20000-point scan at width 128). Above glibc's mmap threshold (32 MB) every
# such temporary is a fresh mapping whose pages fault in on first touch (3-10x the cost
# of the arithmetic on these VMs), and autograd would keep some of them for backward.
# The two functions below therefore work in row chunks of about _CHUNK floats, never
# save a gathered tensor, and redo the gather in backward (cheaper than storing it).
# On CUDA the caching allocator recycles blocks, and fewer, larger launches win.
_CHUNK = 1 << 21  # floats per gathered chunk on CPU: 8 MB
_CHUNK_CUDA = 1 << 26  # 256 MB


def _row_chunks(nq: int, per_row: int, device: torch.device):
    size = _CHUNK_CUDA if device.type == "cuda" else _CHUNK
    step = max(1, size // max(per_row, 1))
    return [(a, min(a + step, nq)) for a in range(0, nq, step)]


class _Aggregate(torch.autograd.Function):
    """wf[i] = w[i] @ x[idx[i]]: (Nq, 15, K) x gathered (Nq, K, C) -> (Nq, 15, C)."""

    @staticmethod
    def forward(ctx, w, x, idx):
        nq, k = idx.shape
        ctx.w_dtype = w.dtype
        w = w.to(x.dtype)  # under autocast x may be half while influences stay float32
        out = x.new_empty((nq, w.shape[1], x.shape[1]))
        for a, b in _row_chunks(nq, k * x.shape[1], x.device):
            g = x.index_select(0, idx[a:b].reshape(-1)).view(b - a, k, -1)
            torch.bmm(w[a:b], g, out=out[a:b])
        # x is needed again only for the influences' gradient (deformable kernels).
        ctx.save_for_backward(w, x if ctx.needs_input_grad[0] else None, idx)
        ctx.x_meta = (x.shape, x.dtype, x.device)
        return out

    @staticmethod
    def backward(ctx, grad):
        w, x, idx = ctx.saved_tensors
        nq, k = idx.shape
        shape, dtype, device = ctx.x_meta
        c = shape[1]
        gx = torch.zeros(shape, dtype=dtype, device=device) if ctx.needs_input_grad[1] else None
        gw = w.new_empty(w.shape) if ctx.needs_input_grad[0] else None  # contiguous
        grad = grad.contiguous()
        for a, b in _row_chunks(nq, k * c, grad.device):
            flat = idx[a:b].reshape(-1)
            if gx is not None:
                gn = torch.bmm(w[a:b].transpose(1, 2), grad[a:b])  # (n, K, C)
                gx.index_add_(0, flat, gn.view(-1, c))
            if gw is not None:
                g = x.index_select(0, flat).view(b - a, k, c)
                torch.bmm(grad[a:b], g.transpose(1, 2), out=gw[a:b])
        return (None if gw is None else gw.to(ctx.w_dtype)), gx, None


class _MaxPool(torch.autograd.Function):
    """out[i, c] = max_j x[idx[i, j], c] (x already padded with the zero shadow row)."""

    @staticmethod
    def forward(ctx, x, idx):
        nq, k = idx.shape
        out = x.new_empty((nq, x.shape[1]))
        src = torch.empty((nq, x.shape[1]), dtype=torch.long, device=x.device)
        for a, b in _row_chunks(nq, k * x.shape[1], x.device):
            g = x.index_select(0, idx[a:b].reshape(-1)).view(b - a, k, -1)
            vals, arg = g.max(1)
            out[a:b] = vals
            src[a:b] = idx[a:b].gather(1, arg)  # which support won, per channel
        ctx.save_for_backward(src)
        ctx.n_support = x.shape[0]
        return out

    @staticmethod
    def backward(ctx, grad):
        (src,) = ctx.saved_tensors
        c = grad.shape[1]
        gx = grad.new_zeros((ctx.n_support * c,))
        # A flat index_add rather than a 2-D scatter_add: index_add has a deterministic
        # CUDA kernel under torch.use_deterministic_algorithms (Lightning's
        # deterministic=True), 2-D scatter_add does not in every torch version.
        flat = (src * c + torch.arange(c, device=src.device)).reshape(-1)
        gx.index_add_(0, flat, grad.contiguous().reshape(-1))
        return gx.view(ctx.n_support, c), None


def _max_pool(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """(Nq, C) max of x (Ns, C) over idx (Nq, K); the shadow row is zero, as in KPConv."""
    x_pad = torch.cat([x, x.new_zeros((1, x.shape[1]))], 0)
    return _MaxPool.apply(x_pad, idx)


# --------------------------------------------------------------------------- the op
class _Neighbourhood:
    """Geometry shared by every conv on one (queries, supports, idx) triple in a forward:
    the shadow-padded supports, the neighbour counts, and rigid influences by kernel."""

    __slots__ = ("q_pts", "s_pts", "idx", "s_pad", "idx_safe", "count", "influences")

    def __init__(self, q_pts: torch.Tensor, s_pts: torch.Tensor, idx: torch.Tensor):
        ns = s_pts.shape[0]
        self.q_pts, self.s_pts, self.idx = q_pts, s_pts, idx
        self.s_pad = torch.cat([s_pts, s_pts.new_full((1, 3), _FAR)], 0)
        valid = idx < ns
        # Shadow slots have zero influence, so any real row can stand in for the zero
        # feature: no padded copy of the features per conv.
        self.idx_safe = torch.where(valid, idx, torch.zeros_like(idx))
        # KPConv-PyTorch normalises by the neighbour count, so sparse borders and dense
        # patches give features on one scale.
        self.count = valid.sum(1, keepdim=True).clamp_min(1)
        self.influences: dict = {}


class KPConv(nn.Module):
    """Kernel point convolution with linear influence (rigid, or deformable).

    out_i = 1/|N_i| sum_{j in N_i} sum_k max(0, 1 - |x_j - x_i - kp_k| / extent) W_k f_j

    Args:
        in_channels, out_channels: feature widths.
        radius: neighbourhood radius in metres; kernel points lie within it.
        extent: influence distance of a kernel point in metres (KPConv: 1.2 x grid).
        kernel: (15, 3) unit-radius disposition (already rotated); scaled by `radius`.
        deformable: learn per-point kernel offsets with a rigid KPConv (zero-initialised,
            so training starts rigid), as KPConv's deformable variant.
        kernel_key: convs with the same key hold the same disposition, so one forward
            computes their influences once.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        radius: float,
        extent: float,
        kernel: np.ndarray,
        deformable: bool = False,
        kernel_key=None,
    ):
        super().__init__()
        self.in_channels, self.out_channels = in_channels, out_channels
        self.radius, self.extent = float(radius), float(extent)
        kp = torch.as_tensor(np.asarray(kernel) * radius, dtype=torch.float32)
        # A buffer, not a parameter: the disposition travels in checkpoints, so a model
        # reloads identically whatever the local kernel cache holds.
        self.register_buffer("kernel_points", kp)
        self.num_kernel = kp.shape[0]
        self.kernel_key = kernel_key if kernel_key is not None else id(self)
        self.weight = nn.Parameter(torch.empty(self.num_kernel, in_channels, out_channels))
        # Uniform with the fan-in of one output: 15 kernel points x in_channels.
        bound = 1.0 / math.sqrt(self.num_kernel * in_channels)
        nn.init.uniform_(self.weight, -bound, bound)
        self.deformable = deformable
        if deformable:
            self.offset_conv = KPConv(in_channels, 3 * self.num_kernel, radius, extent, kernel,
                                      kernel_key=kernel_key)
            nn.init.zeros_(self.offset_conv.weight)
            self.offset_bias = nn.Parameter(torch.zeros(3 * self.num_kernel))
        self.last_regularizer: torch.Tensor | None = None

    def influence(self, nb: _Neighbourhood, kp: torch.Tensor) -> torch.Tensor:
        """(Nq, 15, K) linear influence of each neighbour on each kernel point.

        kp: (15, 3) rigid or (Nq, 15, 3) deformed, metres. Squared distances by
        |a|^2 + |b|^2 - 2ab, so no (Nq, K, 15, 3) difference tensor is formed; the rigid
        path (no autograd) works in place on one (Nq, K, 15) buffer.
        """
        # Never in half precision: the shadow point at 1e6 m overflows float16 and
        # centimetre offsets lose their digits.
        with torch.autocast(nb.q_pts.device.type, enabled=False):
            ft = torch.promote_types(nb.q_pts.dtype, torch.float32)
            rel = nb.s_pad[nb.idx].to(ft) - nb.q_pts.to(ft).unsqueeze(1)  # (Nq, K, 3) m
            kp = kp.to(ft)
            rel2 = (rel * rel).sum(-1, keepdim=True)
            if kp.dim() == 2:  # rigid: no grad, in place
                d = (rel @ kp.t()).mul_(-2.0).add_(rel2).add_((kp * kp).sum(-1))
                d = d.clamp_min_(0.0).sqrt_().mul_(-1.0 / self.extent).add_(1.0).clamp_min_(0.0)
                return d.transpose(1, 2)
            cross = torch.bmm(rel, kp.transpose(1, 2))
            d2 = (rel2 + (kp * kp).sum(-1).unsqueeze(1) - 2.0 * cross).clamp_min(0.0)
            return (1.0 - torch.sqrt(d2 + 1e-12) / self.extent).clamp_min(0.0).transpose(1, 2)

    def forward(self, nb: _Neighbourhood, x: torch.Tensor) -> torch.Tensor:
        """nb: the (queries (Nq, 3), supports (Ns, 3), idx (Nq, K)) neighbourhood;
        x (Ns, C) support features. Returns (Nq, out_channels)."""
        nq = nb.idx.shape[0]
        if self.deformable:
            offsets = self.offset_conv(nb, x) + self.offset_bias
            kp = self.kernel_points.unsqueeze(0) + offsets.view(nq, self.num_kernel, 3) * self.extent
            w = self.influence(nb, kp)
            self.last_regularizer = self._regularizer(nb, kp)
        else:
            w = nb.influences.get(self.kernel_key)
            if w is None:
                with torch.no_grad():  # geometry only: nothing to learn, nothing to save
                    w = self.influence(nb, self.kernel_points)
                nb.influences[self.kernel_key] = w
        wf = _Aggregate.apply(w, x, nb.idx_safe)  # (Nq, 15, C)
        out = wf.reshape(nq, -1) @ self.weight.reshape(-1, self.out_channels)
        return out / nb.count.to(out.dtype)

    def _regularizer(self, nb: _Neighbourhood, kp: torch.Tensor) -> torch.Tensor:
        """KPConv's deformation losses (in extents): fitting (each deformed kernel point
        near some neighbour) + repulsion (kernel points closer than one extent)."""
        rel = (nb.s_pad[nb.idx] - nb.q_pts.unsqueeze(1)) / self.extent  # (Nq, K, 3)
        kpn = kp / self.extent
        fit = torch.cdist(kpn, rel).pow(2).min(-1).values.sum(-1).mean()
        dk = torch.cdist(kpn, kpn)  # (Nq, 15, 15)
        eye = torch.eye(self.num_kernel, device=kp.device, dtype=torch.bool)
        rep = (dk - 1.0).clamp_max(0.0).pow(2).masked_fill(eye, 0.0).sum((-1, -2)).mean()
        return fit + rep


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
    """

    def __init__(
        self,
        out_channels: int = 6,
        first_features: int = 64,
        num_levels: int = 5,
        blocks: list[int] | tuple[int, ...] | None = None,
        first_grid: float = 0.02,
        conv_radius: float = 2.5,
        kp_extent: float = 1.2,
        num_kernel_points: int = 15,
        max_neighbors: int | list[int] | tuple[int, ...] | None = None,
        down: str = "strided",
        deformable: bool = False,
        deform_from_level: int = 2,
        in_features: str = "ones",
        output_activation: str | None = "sigmoid",
        bn_momentum: float = 0.1,
        kernel_seed: int = 0,
        kernel_rotation: str = "level",
        kernel_cache_dir: str | None = None,
        workers: int = 1,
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
        self._precompute = KPConvPrecompute(first_grid, num_levels, conv_radius, max_neighbors, workers)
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

    def make_precompute(self) -> KPConvPrecompute:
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
