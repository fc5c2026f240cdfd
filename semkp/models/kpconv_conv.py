"""The kernel point convolution of KPConv (Thomas et al., ICCV 2019) and its autograd kernels.

This module holds the low-level op that `semkp.models.kpconv` builds its blocks and
`KPConvNet` from: the chunked custom autograd functions that gather neighbour features
(`_Aggregate`: influences x gathered features; `_MaxPool`: max over a neighbourhood, and
`_max_pool`, its shadow-padded form), `_Neighbourhood` (the geometry shared by every conv
on one queries/supports/neighbours triple in a forward) and the `KPConv` layer itself,
rigid or deformable. The cost notes of `semkp.models.kpconv` describe how the convolution
avoids the (N, K, 15, C) tensor; the comment above `_CHUNK` why it works in row chunks.
"""
from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn as nn

__all__ = ["KPConv"]

_FAR = 1e6  # metres: the shadow point's coordinate; its linear influence is exactly 0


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

