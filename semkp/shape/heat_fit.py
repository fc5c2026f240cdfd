"""Where a keypoint is, read off the shape of its heat around a start (vectorised torch).

    heat (B, n, m), points (B, n, 3) metres, start (B, m, 3) metres -> (B, m, 3) metres

The network regresses, per point i and keypoint j, an RBF of the geodesic distance d_ij
from the point to the keypoint: exp(-(eps d / max d)^2) (the reference target) or
exp(-eps d^2) (the paper's). Both give d = s * sqrt(-log heat) with one scale s per scan
and keypoint (max d / eps, or 1 / sqrt(eps)). So every point near the keypoint says how
far it is from it, not only the hottest one: the keypoint is the place x whose
distances to those points best match what their heats say,

    x, s = argmin  sum_i rho(|p_i - x| - s * r_i),   r_i = sqrt(-log(h_i / h_peak)),

over the points within `radius` of the start whose heat is at least `min_relative` of
the hottest point there (h_peak; dividing by it forgives a network whose peak falls
short of 1). Near the keypoint the geodesic distance is the straight one, so this is a
multilateration: it finds a keypoint between points, and inside a hole where its
cameras are missing, from the points around the hole, which the heat-weighted mean
of `refined` (a mean of points, on the cloud) cannot.

x moves only in the tangent plane at its start (the selected points' weighted
principal plane): a heat on a surface says where along the surface the keypoint is,
hardly how far off it, and a fit free in 3-D drifts along the normal. rho is the
soft-L1 loss of scale `robust_scale` (m), so a few points whose heat is off do not pull
the fit. It is minimised by Levenberg-Marquardt on the reweighted residuals (a step is
kept only where it lowers the loss) for the 3 unknowns (x in the plane, s) of every
scan and keypoint at once. A fit that has fewer than MIN_POINTS points, a scale that is
not positive, or that lands farther than `radius` from its start keeps the start.

What it cannot do: in a hole the hottest remaining point (on the rim) is taken as the
peak, so the rim reads as distance 0; the fit is exact for a hole centred on the
keypoint and pulled towards the nearer rim otherwise.

Measured on validation scans only (experiments/heat_fit/): see docs/shape.md.
"""
from __future__ import annotations

import torch

from semkp.errors import SemkpError

#: The defaults of the two knobs not chosen on validation: a point is used from this
#: share of the local peak heat (r <= 1.27, a few tens of centimetres at the reference
#: target's width) and residuals beyond this many metres are down-weighted. Both sit in
#: the middle of the range that scored alike on two models' validation scans
#: (experiments/heat_fit/). A change here changes decoded keypoints: bump
#: semkp.shape.decode.DECODER_VERSION.
MIN_RELATIVE = 0.2
ROBUST_SCALE = 0.02
#: Fewer points than this in a fit: keep the start (4 unknowns need a margin).
MIN_POINTS = 8
#: Levenberg-Marquardt iterations.
ITERATIONS = 20
#: Levenberg damping, relative to the normal matrix's diagonal.
DAMPING = 1e-3
#: Heat ratios below this count as this (r stays finite).
RATIO_EPS = 1e-4
#: Points kept per keypoint at most: the hottest of those selected (a 25 cm ball holds
#: ~1500 of 20000 points; the cap bounds memory for dense clouds).
MAX_POINTS = 4096


def check_fit(radius: float, min_relative: float, robust_scale: float) -> None:
    """SemkpError for knobs the fit cannot use (radius 0 means the fit is off)."""
    if not radius >= 0:
        raise SemkpError(f"heat fit: radius = {radius}, expected >= 0 metres (0: off)")
    if not 0 < min_relative < 1:
        raise SemkpError(f"heat fit: min_relative = {min_relative}, expected in (0, 1)")
    if not robust_scale > 0:
        raise SemkpError(f"heat fit: robust_scale = {robust_scale}, expected > 0 metres")


def fit_keypoints(heat: torch.Tensor, points: torch.Tensor, start: torch.Tensor,
                  radius: float, min_relative: float = MIN_RELATIVE,
                  robust_scale: float = ROBUST_SCALE) -> torch.Tensor:
    """heat (B, n, m), points (B, n, 3), start (B, m, 3) metres -> (B, m, 3) metres,
    each keypoint fitted to its heat around its start (module docstring). radius 0:
    the start, unchanged."""
    check_fit(radius, min_relative, robust_scale)
    if radius == 0:
        return start.clone()
    B, n, m = heat.shape
    h = heat.detach().double()
    p = points.detach().double()
    x0 = start.detach().double()
    # (B, m, n) squared distances of every point to each start, by differences
    d2 = (p.unsqueeze(1) - x0.unsqueeze(2)).square().sum(-1)
    ht = h.transpose(1, 2)                                                  # (B, m, n)
    near = d2 <= radius * radius
    peak = torch.where(near, ht, torch.full_like(ht, -torch.inf)).amax(-1, keepdim=True)
    ratio = ht / peak.clamp_min(1e-12)
    sel = near & (ratio >= min_relative) & (peak > 0)
    # compact each channel's selected points to the front: (B, m, K), the hottest first
    k = int(min(max(int(sel.sum(-1).max()), 1), MAX_POINTS))
    key = torch.where(sel, ratio, torch.full_like(ratio, -1.0))
    top, rows = torch.topk(key, k, dim=-1)                                  # (B, m, K)
    valid = top >= min_relative
    q = torch.gather(p.unsqueeze(1).expand(B, m, n, 3), 2, rows.unsqueeze(-1).expand(B, m, k, 3))
    r = torch.sqrt(-torch.log(top.clamp(RATIO_EPS, 1.0)))                   # (B, m, K)
    vf = valid.double()
    count = vf.sum(-1)                                                      # (B, m)
    # x moves in the selected points' weighted principal plane (the surface's tangent
    # plane at the keypoint) only: a heat on a surface barely says how far off the surface
    # the keypoint is, and a fit free in 3-D drifts along the normal (on two models'
    # validation scans the plane fit had 0.1-0.2 cm lower RMSE: experiments/heat_fit/)
    w0 = vf * top
    c = (w0.unsqueeze(-1) * q).sum(-2) / w0.sum(-1, keepdim=True).clamp_min(1e-12)
    dq = (q - c.unsqueeze(-2)) * w0.unsqueeze(-1).sqrt()
    _, vec = torch.linalg.eigh(dq.transpose(-1, -2) @ dq + 1e-12 * torch.eye(3, dtype=h.dtype))
    U = vec[..., 1:]                                                        # (B, m, 3, 2)
    c2 = float(robust_scale) ** 2

    def residual(x, s):
        diff = x.unsqueeze(2) - q                                           # (B, m, K, 3)
        dist = diff.norm(dim=-1).clamp_min(1e-9)
        e = dist - s.unsqueeze(-1) * r                                      # (B, m, K)
        cost = (vf * 2.0 * c2 * (torch.sqrt(1.0 + e * e / c2) - 1.0)).sum(-1)
        return diff, dist, e, cost

    # start: x at the start, s by least squares given x
    x = x0.clone()
    dist = (q - x.unsqueeze(2)).norm(dim=-1)
    s = (vf * dist * r).sum(-1) / (vf * r * r).sum(-1).clamp_min(1e-12)
    diff, dist, e, cost = residual(x, s)
    lam = torch.full_like(cost, DAMPING)
    k_dir = U.shape[-1]
    eye = torch.eye(k_dir + 1, dtype=h.dtype)
    for _ in range(ITERATIONS):
        # Levenberg-Marquardt on the soft-L1 loss by reweighting: a step is taken where
        # it lowers the cost (the damping then halves), else refused (the damping x10)
        w = vf / torch.sqrt(1.0 + e * e / c2)
        J = torch.cat([((diff / dist.unsqueeze(-1)).unsqueeze(-2) @ U.unsqueeze(2)).squeeze(-2),
                       -r.unsqueeze(-1)], -1)                               # (B, m, K, k+1)
        Jw = J * w.unsqueeze(-1)
        A = Jw.transpose(-1, -2) @ J
        g = (Jw * e.unsqueeze(-1)).sum(-2)
        A = A + lam[..., None, None] * torch.diag_embed(torch.diagonal(A, dim1=-2, dim2=-1)) + 1e-12 * eye
        step = torch.linalg.solve(A, -g.unsqueeze(-1)).squeeze(-1)
        x_new = x + (U @ step[..., :k_dir].unsqueeze(-1)).squeeze(-1)
        s_new = s + step[..., k_dir]
        d_new, dist_new, e_new, cost_new = residual(x_new, s_new)
        better = cost_new < cost
        b3 = better.unsqueeze(-1)
        x, s = torch.where(b3, x_new, x), torch.where(better, s_new, s)
        diff = torch.where(b3.unsqueeze(-1), d_new, diff)
        dist, e = torch.where(b3, dist_new, dist), torch.where(b3, e_new, e)
        cost = torch.where(better, cost_new, cost)
        lam = torch.where(better, lam * 0.5, lam * 10.0).clamp(1e-9, 1e9)
    ok = (count >= MIN_POINTS) & (s > 0) & ((x - x0).norm(dim=-1) <= radius) & torch.isfinite(x).all(-1)
    out = torch.where(ok.unsqueeze(-1), x, x0)
    return out.to(dtype=start.dtype, device=start.device)
