"""Where a keypoint is, read off the shape of its heat around a start (vectorised: torch, the
iterations in numpy).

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
scan and keypoint at once (in numpy: _levenberg_marquardt). A fit that has fewer than
MIN_POINTS points, a scale that is not positive, or that lands farther than `radius`
from its start keeps the start.

What it cannot do: in a hole the hottest remaining point (on the rim) is taken as the
peak, so the rim reads as distance 0; the fit is exact for a hole centred on the
keypoint and pulled towards the nearer rim otherwise. With the peak height free
(peak "free", _free_peak) the fit is exact in a hole off the keypoint too, but on a
complete heat the local peak is the better anchor; peak "hole" uses the free peak only
where the keypoint has lost its support (hole_mask: few points around the adopted fit's
keypoint, against the checkpoint's reference and the scan's own density); peak "blend"
takes both fits, (1 - share) x_local + share x_free: their errors differ (the local one
pulled to a hole's rim, the free one looser on a complete heat), so where they are about
equally large their mean beats either (the share is chosen on validation scans).

Measured on validation scans only (experiments/heat_fit/): see docs/shape.md.
"""
from __future__ import annotations

import numpy as np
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
#: How the heats are read: against the hottest point near the start ("local"), with the
#: peak height free (_free_peak), free only where the keypoint has lost its support
#: ("hole": hole_mask), or both fits blended ("blend": share of the free one).
PEAKS = ("local", "free", "hole", "blend")
#: Metres: a keypoint's support is the number of input points within this of it. 8 cm
#: told an occluded keypoint (its two main cameras dropped) from a clean one best of 3,
#: 5 and 8 cm on two models' validation scans (AUROC 0.93 / 0.92, normalised per
#: keypoint; the peak heat: 0.61 / 0.25; experiments/heat_fit/).
SUPPORT_RADIUS = 0.08
#: Peak "hole": the free peak where a keypoint's support, over its reference and over the
#: scan's median of that ratio, is below this. 0.5-0.7 scored alike on those validation
#: scans; 0.5 switches 1-3 % of clean keypoints and about half of the occluded ones.
HOLE_SUPPORT = 0.5


def check_fit(radius: float, min_relative: float, robust_scale: float, peak: str = "local",
              support_ref=None, hole_support: float = HOLE_SUPPORT, share: float = 0.0) -> None:
    """SemkpError for knobs the fit cannot use (radius 0 means the fit is off)."""
    if not radius >= 0:
        raise SemkpError(f"heat fit: radius = {radius}, expected >= 0 metres (0: off)")
    if not 0 < min_relative < 1:
        raise SemkpError(f"heat fit: min_relative = {min_relative}, expected in (0, 1)")
    if not robust_scale > 0:
        raise SemkpError(f"heat fit: robust_scale = {robust_scale}, expected > 0 metres")
    check_peak(peak)
    if peak == "hole" and radius > 0:
        check_support(support_ref, hole_support)
    check_share(share)


def check_peak(peak, key: str = "heat fit: peak") -> str:
    """peak; SemkpError naming it as `key` unless it is one of PEAKS (the fit, the
    decoder settings and the training module each check it under their own name)."""
    if peak not in PEAKS:
        raise SemkpError(f"{key} = {peak!r}, expected one of {', '.join(PEAKS)}")
    return peak


def check_share(share, who: str = "heat fit") -> float:
    """share as a float; SemkpError (its message starting with `who`) unless in [0, 1]."""
    try:
        v = float(share)
    except (TypeError, ValueError):
        v = float("nan")
    if not 0.0 <= v <= 1.0:
        raise SemkpError(f"{who}: share = {share!r}, expected the free fit's share in [0, 1] "
                         "(peak 'blend')")
    return v


def check_support(support_ref, hole_support: float, who: str = "heat fit") -> None:
    """SemkpError (its message starting with `who`) unless support_ref is a list of
    positive counts and hole_support in (0, 1]."""
    if support_ref is None or not len(support_ref) or not all(float(c) > 0 for c in support_ref):
        raise SemkpError(f"{who}: peak 'hole' needs support_ref, each keypoint's reference "
                         f"count of points (> 0), got {support_ref!r}")
    if not 0 < hole_support <= 1:
        raise SemkpError(f"{who}: hole_support = {hole_support}, expected in (0, 1]")


def support_counts(points: torch.Tensor, X: torch.Tensor, radius: float = SUPPORT_RADIUS) -> torch.Tensor:
    """points (B, n, 3), X (B, m, 3) metres -> (B, m) float: how many points lie within
    `radius` of each keypoint (its support: a keypoint whose cameras are missing has few)."""
    d = torch.cdist(X.double(), points.double(), compute_mode="donot_use_mm_for_euclid_dist")
    return (d <= radius).sum(-1).double()


def hole_mask(support: torch.Tensor, support_ref, hole_support: float = HOLE_SUPPORT) -> torch.Tensor:
    """support (B, m) counts, support_ref (m,) -> (B, m) bool: the keypoints whose support
    over its reference, divided by the scan's median of that ratio (so a scan denser or
    sparser overall, a larger or smaller animal, is read against itself), is below
    hole_support."""
    ref = torch.as_tensor(np.asarray(support_ref, np.float64), dtype=support.dtype)
    if ref.shape[-1] != support.shape[-1]:
        raise SemkpError(f"heat fit: support_ref has {ref.shape[-1]} keypoints, the heat {support.shape[-1]}")
    q = support / ref.clamp_min(1e-12)
    med = torch.quantile(q, 0.5, dim=-1, keepdim=True)   # the mean of the two middle ones
    return q < hole_support * med


def fit_keypoints(heat: torch.Tensor, points: torch.Tensor, start: torch.Tensor,
                  radius: float, min_relative: float = MIN_RELATIVE,
                  robust_scale: float = ROBUST_SCALE, peak: str = "local",
                  support_ref=None, hole_support: float = HOLE_SUPPORT,
                  share: float = 0.0, with_free: bool = False):
    """heat (B, n, m), points (B, n, 3), start (B, m, 3) metres -> (B, m, 3) metres,
    each keypoint fitted to its heat around its start (module docstring). radius 0:
    the start, unchanged. peak "local": the heats are read against the hottest point
    near the start; "free": the peak height is a free unknown (_free_peak); "hole":
    local, but free where the local fit's keypoint has lost its support (hole_mask, with
    support_ref (m,) the reference counts and hole_support the threshold); "blend":
    (1 - share) * local + share * free, the local fit where the free one failed.
    with_free: -> (that fit, the free-peak fit (B, m, 3)), both from one selection of
    points (the free one exactly as peak "free" gives it; the missing-camera reading
    wants both, and the selection is most of a fit's time outside the iterations)."""
    check_fit(radius, min_relative, robust_scale, peak, support_ref, hole_support, share)
    if radius == 0:
        return (start.clone(), start.clone()) if with_free else start.clone()
    B, n, m = heat.shape
    h = heat.detach().double()
    p = points.detach().double()
    x0 = start.detach().double()
    # (B, m, n) distances of every point to each start, by differences (cdist's own
    # kernel: ~5 x faster than broadcast differences, and exact unlike its matmul mode)
    near = torch.cdist(x0, p, compute_mode="donot_use_mm_for_euclid_dist") <= radius
    pc, xc = p.transpose(1, 2).contiguous().unbind(1), x0.unbind(-1)       # 3 x (B, n), 3 x (B, m)
    # only the points near some start go on (a few thousand of 20000): the selection
    # below is the same, its top-k ~5 x cheaper
    cols = near.any(1).any(0).nonzero().squeeze(1)
    near, ht = near[..., cols], h[:, cols].transpose(1, 2)                  # (B, m, n')
    pc, n = [c[:, cols] for c in pc], int(cols.numel())
    local_peak = torch.where(near, ht, torch.full_like(ht, -torch.inf)).amax(-1, keepdim=True)
    ratio = ht / local_peak.clamp_min(1e-12)
    sel = near & (ratio >= min_relative) & (local_peak > 0)
    # compact each channel's selected points to the front: (B, m, K), the hottest first
    k = int(min(max(int(sel.sum(-1).max()), 1), MAX_POINTS))
    key = torch.where(sel, ratio, torch.full_like(ratio, -1.0))
    top, rows = torch.topk(key, k, dim=-1)                                  # (B, m, K)
    valid = top >= min_relative
    # each selected point's offset from the start, per coordinate: 3 x (B, m, K)
    rel = [pc[i].unsqueeze(1).expand(B, m, n).gather(2, rows) - xc[i].unsqueeze(2) for i in range(3)]
    vf = valid.double()
    count = vf.sum(-1)                                                      # (B, m)
    # x moves in the selected points' weighted principal plane (the surface's tangent
    # plane at the keypoint) only: a heat on a surface barely says how far off the surface
    # the keypoint is, and a fit free in 3-D drifts along the normal (on two models'
    # validation scans the plane fit had 0.1-0.2 cm lower RMSE: experiments/heat_fit/)
    w0 = vf * top
    q = torch.stack(rel, -1)                                                # (B, m, K, 3)
    c = (w0.unsqueeze(-1) * q).sum(-2) / w0.sum(-1, keepdim=True).clamp_min(1e-12)
    dq = (q - c.unsqueeze(-2)) * w0.unsqueeze(-1).sqrt()
    _, vec = torch.linalg.eigh(dq.transpose(-1, -2) @ dq + 1e-12 * torch.eye(3, dtype=h.dtype))
    U = vec[..., 1:]                                                        # (B, m, 3, 2)
    # the fit in the plane's coordinates: x = start + U a, so |x - q|^2 =
    # |a - qu|^2 + qn^2 with qu = (qu0, qu1) and qn each point's in-plane and normal
    # offsets from the start (computed once; every step below is on (B, m, K) tensors)
    plane = lambda v: sum(rel[i] * v[..., i].unsqueeze(-1) for i in range(3))
    qu0, qu1 = plane(vec[..., 1]), plane(vec[..., 2])
    qn2 = plane(vec[..., 0]).square()

    def placed(a) -> torch.Tensor:
        """a0, a1, s (B, m) of a solver -> its keypoints, the start where it failed."""
        a0, a1, s = (torch.from_numpy(v).to(h.dtype) for v in a)
        x = x0 + a0.unsqueeze(-1) * U[..., 0] + a1.unsqueeze(-1) * U[..., 1]
        ok = (count >= MIN_POINTS) & (s > 0) & ((x - x0).norm(dim=-1) <= radius) & torch.isfinite(x).all(-1)
        return torch.where(ok.unsqueeze(-1), x, x0), ok

    if peak != "local" or with_free:
        free, free_ok = placed(_free_peak(*(t.cpu().numpy() for t in (qu0, qu1, qn2, top, vf))))
    if peak != "free":
        r = torch.sqrt(-torch.log(top.clamp(RATIO_EPS, 1.0)))               # (B, m, K)
        local, _ = placed(_levenberg_marquardt(*(t.cpu().numpy() for t in (qu0, qu1, qn2, r, vf)),
                                               float(robust_scale) ** 2))
    if peak == "local":
        out = local
    elif peak == "free":
        out = free
    elif peak == "blend":
        a = float(share)
        out = torch.where(free_ok.unsqueeze(-1), (1.0 - a) * local + a * free, local)
    else:  # the free peak only where the local fit's keypoint has few points around it
        hole = hole_mask(support_counts(p, local), support_ref, hole_support) & free_ok
        out = torch.where(hole.unsqueeze(-1), free, local)
    back = lambda x: x.to(dtype=start.dtype, device=start.device)
    return (back(out), back(free)) if with_free else back(out)


def _levenberg_marquardt(qu0, qu1, qn2, r, vf, c2: float):
    """The fit's iterations in numpy float64 (B, m, K) arrays -> a0, a1, s (B, m).

    In numpy because the work is ~45 small operations a step on ~10^4 numbers, where
    torch's per-operation cost (~10 us) was 3/4 of the time. Levenberg-Marquardt on the
    soft-L1 loss by reweighting: a step is taken where it lowers the cost (the damping
    then halves), else refused (the damping x10)."""
    neg_r = -r
    eye = np.eye(3)

    def residual(a0, a1, s):
        du0, du1 = a0[..., None] - qu0, a1[..., None] - qu1
        dist = np.maximum(np.sqrt(du0 * du0 + du1 * du1 + qn2), 1e-9)
        e = dist + s[..., None] * neg_r                                     # dist - s r
        root = np.sqrt(1.0 + e * e / c2)
        cost = (vf * (root - 1.0)).sum(-1) * (2.0 * c2)
        return [du0, du1, dist, e, root], cost

    # start: x at the start, s by least squares given x
    a = np.zeros((3,) + qu0.shape[:-1])                                     # a0, a1, s
    dist = np.sqrt(qu0 * qu0 + qu1 * qu1 + qn2)
    a[2] = (vf * dist * r).sum(-1) / np.maximum((vf * r * r).sum(-1), 1e-12)
    state, cost = residual(*a)
    lam = np.full_like(cost, DAMPING)
    # the Jacobian (B, m, 3, K), written in place each step through J (3, B, m, K), a
    # view of it; its last row, -r, does not change
    Jm = np.empty(qu0.shape[:-1] + (3, qu0.shape[-1]))
    J = np.moveaxis(Jm, -2, 0)
    J[2] = neg_r
    for _ in range(ITERATIONS):
        du0, du1, dist, e, root = state
        np.divide(du0, dist, out=J[0])
        np.divide(du1, dist, out=J[1])
        Jw = Jm * (vf / root)[..., None, :]
        A = Jw @ Jm.swapaxes(-1, -2)                                        # (B, m, 3, 3)
        g = (Jw @ e[..., None])[..., 0]                                     # (B, m, 3)
        A = A + lam[..., None, None] * (A * eye) + 1e-12 * eye
        step = np.linalg.solve(A, -g[..., None])[..., 0]
        a_new = a + np.moveaxis(step, -1, 0)
        state_new, cost_new = residual(*a_new)
        better = cost_new < cost
        a = np.where(better, a_new, a)
        kept = better[..., None]
        state = [np.where(kept, x, y) for x, y in zip(state_new, state)]
        cost = np.where(better, cost_new, cost)
        lam = np.clip(np.where(better, lam * 0.5, lam * 10.0), 1e-9, 1e9)
    return a


def _free_peak(qu0, qu1, qn2, ratio, vf):
    """The fit with the peak height free, in numpy float64 (B, m, K) arrays -> a0, a1,
    s (B, m); s = 1 / sqrt(g), not positive where the fit failed.

    The heat is a Gaussian of the distance, log h = log h0 - |x - q|^2 / s^2; with
    x = start + U a and a point's in-plane offset u and normal offset v from the start,

        log h = c + b . u - g (|u|^2 + v^2),     g = 1 / s^2, a = b / (2 g),

    linear in (c, b, g): one weighted least-squares solve (weights h^2, as the noise of
    log h is that of h over h). h0 is free, so in a hole (the keypoint's cameras
    missing) the peak is put where the curvature of the heats around it says, not on
    the rim's hottest point. `ratio` is h over the local peak: its log differs from
    log h by a constant per keypoint, which c takes."""
    y = np.log(np.maximum(ratio, RATIO_EPS))
    X = np.stack([np.ones_like(qu0), qu0, qu1, -(qu0 * qu0 + qu1 * qu1 + qn2)], -2)   # (B, m, 4, K)
    Xw = X * (vf * ratio * ratio)[..., None, :]
    M = Xw @ X.swapaxes(-1, -2) + 1e-12 * np.eye(4)                                   # (B, m, 4, 4)
    theta = np.linalg.solve(M, (Xw @ y[..., None]))[..., 0]                           # (B, m, 4)
    g = theta[..., 3]
    safe = np.where(g > 0, g, 1.0)
    a0, a1 = theta[..., 1] / (2 * safe), theta[..., 2] / (2 * safe)
    s = np.where(g > 0, 1.0 / np.sqrt(safe), -1.0)
    return np.stack([a0, a1, s])
