"""The shape decoder: the configuration of keypoints that is both hot and forms an animal.

    heat (n, m) in [0, 1], points (n, 3) metres, a ShapeModel
      -> keypoints (m, 3) metres, the chosen points, which keypoints were placed from the
         others, the configuration's d2 under the shape model, and its energy (the
         scan's plausibility: higher is less plausible)

1. Candidates: per keypoint, the modes of its heat: among its `top_points` hottest
   points, those with no hotter point within `nms_radius` (local maxima, not the flanks
   of one peak), the hottest `n_candidates` of them, keeping modes with at least
   `min_relative_heat` of the peak. Each mode is refined as `refined` refines the argmax (the heat-weighted mean
   of the points within `radius`), so the search scores the positions it will return.
   One more candidate per keypoint is "placed": the conditional mean of the shape model
   given the other keypoints, for a keypoint whose heat has no support (its cameras
   missing). At most one keypoint of a configuration is placed.
2. Energy of a configuration: sum_j -log heat_j + weight * d2 / 2, with a placed keypoint
   costing -log missing_heat. d2 >= 0, so the sum of unary costs is a lower bound of the
   energy: configurations are scored in order of that bound, in chunks, and the search
   stops when the bound of the next one exceeds the best energy found. The result is the
   exact minimum over all candidate combinations (branch and bound on a sorted list),
   not a descent from the argmax.
3. Plausibility of a scan: the energy of its decoded configuration. It is high when the
   animal's shape is unusual (d2) or when the decoder had to give up heat to make an
   animal (a weaker mode chosen, a keypoint placed), where d2 alone sees only the
   first (measured as a flag of bad scans in docs/shape.md). `configuration_energy`
   scores a configuration that was not searched (argmax, refined) the same way.
4. Joint refinement (`shape_refine` = tau > 0): the searched keypoints are taken as
   observations with an error of variance tau (m^2 per coordinate) and moved together
   to the most probable configuration under the shape model (ShapeModel.map_refine):
   the search chooses which hot place each keypoint is, this says where in it. tau is
   chosen on the validation split (semkp.shape.fit); 0 leaves the search's keypoints.
   Before it (`heat_fit` = radius > 0), each searched keypoint is fitted to the shape of
   its heat within that radius (semkp.shape.heat_fit: every nearby point's heat says
   how far it is from the keypoint), which places it between points, or in a hole, where
   the heat-weighted mean of the refinement cannot. Radius chosen on validation too.
5. Missing cameras (semkp.shape.cameras; the checkpoint's `camera_ids` and
   `camera_share`, fitted on the clean validation scans): where the scan's camera ids
   show cameras of the rig with no point, each keypoint's expected loss is their summed
   share of its points. A keypoint losing at least `missing_free` is fitted with the
   free peak (unless the fit blends: the blend stays); one losing at least
   `missing_alone` is weighted `missing_weight` in the joint refinement (left to the
   shape model). A scan with every camera, or without camera ids, decodes as without
   the reading. `missing_cameras=False` switches it off.
"""
from __future__ import annotations

import functools

from dataclasses import dataclass, field, replace

import numpy as np
import torch

from semkp.errors import SemkpError
from semkp.shape.cameras import camera_rows
from semkp.shape.heat_fit import HOLE_SUPPORT, fit_keypoints
from semkp.shape.model import ShapeModel
from semkp.shape.settings import DecoderSettings

#: Bumped whenever a change makes the decoder return other keypoints for the same heat
#: (scores kept on disk, the transfer benchmark's raw files, are keyed by it). 2: equal
#: heats ordered by row and a ball's points kept by exact distances, so that weight 0
#: decodes exactly as `refined` (2026-12-22; KPConv's heats have plateaus and sparse balls).
DECODER_VERSION = 2
#: Heat below this counts as this (the unary -log heat stays finite).
HEAT_EPS = 1e-4
#: m^2 added to the squared refinement radius when the fast distances shortlist a ball's
#: points (well above their float32 error); the exact test then decides.
BALL_SLACK = 1e-5
#: Configurations scored at once in the branch-and-bound search.
CHUNK = 4096
#: Rows of the mode test computed at once (its cost is the (t, t) matrix of distances).
NMS_BLOCK = 128


@dataclass
class Candidates:
    """Per keypoint j: positions[j] (k_j, 3) metres (refined), index[j] (k_j,) rows of
    the cloud, unary[j] (k_j,) = -log heat of the mode."""

    positions: list
    index: list
    unary: list
    peak: np.ndarray = field(default=None)  # (m,) the argmax heat of each keypoint


@dataclass
class Decoded:
    """keypoints (m, 3) metres; index (m,) the chosen point per keypoint (-1: placed);
    placed (m,) bool; d2 the chosen configuration's squared Mahalanobis distance under
    the shape model (its plausibility: higher is less plausible); energy; evaluated: how
    many configurations the search scored; missing_cameras: the rig's cameras the scan
    misses as the decoder read them ([]: none; None: not read)."""

    keypoints: np.ndarray
    index: np.ndarray
    placed: np.ndarray
    d2: float
    energy: float
    evaluated: int
    missing_cameras: list | None = None


def unary_cost(heat: np.ndarray) -> np.ndarray:
    """-log heat, heat clipped to [HEAT_EPS, 1]: a candidate's (or a chosen point's)
    share of the energy."""
    return -np.log(np.clip(np.asarray(heat, np.float64), HEAT_EPS, 1.0))


@functools.lru_cache(maxsize=4)
def _not_earlier(t: int) -> torch.Tensor:
    """(t, t) float: +inf where j >= i (topk order: j is not hotter than i), else 0."""
    return torch.zeros(t, t).masked_fill_(torch.ones(t, t, dtype=torch.bool).triu(), float("inf"))


def find_candidates(heat: torch.Tensor, points: torch.Tensor, s: DecoderSettings) -> Candidates:
    """heat (n, m), points (n, 3) (torch, one scan) -> Candidates (numpy)."""
    h = heat.float().clamp(0.0, 1.0)
    p = points.float()
    n, m = h.shape
    t = min(int(s.top_points), n)
    # the t hottest points, equal heats in the order of their rows: KPConv's
    # nearest-neighbour upsampling gives every point of a grid cell the same heat, so a
    # peak is a plateau, and its first row is the one torch.argmax, and so `refined`,
    # centres its ball on; topk orders ties arbitrarily, so without this the first mode
    # could sit elsewhere on the plateau and weight 0 would not decode as refined. Two
    # sorts of the t rows (by row, then stably by heat); a full stable sort of the n
    # points instead costs ~13 ms a scan.
    vals, rows = torch.topk(h, t, dim=0)                                   # (t, m)
    rows, by_row = torch.sort(rows, dim=0)
    vals = torch.gather(vals, 0, by_row)
    vals, by_heat = torch.sort(vals, dim=0, descending=True, stable=True)
    rows = torch.gather(rows, 0, by_heat)
    pos = p[rows]                                                          # (t, m, 3)
    # a mode is a local maximum: no hotter point within nms_radius. Any point hotter than
    # one of the t hottest is itself among them, so the test within them is exact.
    # topk sorts, so "hotter" is "earlier in the list": a strictly lower triangle.
    r2 = float(s.nms_radius) ** 2
    pj = pos.transpose(0, 1).contiguous()                                  # (m, t, 3)
    sq = pj.square().sum(-1)                                               # (m, t)
    # |p_i - p_j|^2 < r2  <=>  |p_j|^2 - 2 p_i.p_j < r2 - |p_i|^2. The right side's
    # |p_j|^2 - 2 p_i.p_j is one batched product of [-2 p_i, 1] and [p_j, |p_j|^2]
    # (torch.cdist is ~10x slower here), added in the same call to the +inf of "j is
    # not earlier than i"; then the nearest earlier point by one float amin. Row i needs
    # columns j < i only: blocks of NMS_BLOCK rows, each to its last column (~3/5 of it)
    a = torch.cat([pj * -2.0, torch.ones(m, t, 1, dtype=pj.dtype)], -1)  # (m, t, 4)
    bt = torch.cat([pj, sq.unsqueeze(-1)], -1).transpose(1, 2).contiguous()  # (m, 4, t)
    mask = _not_earlier(t)
    nearest = torch.cat([torch.baddbmm(mask[lo:lo + NMS_BLOCK, :lo + NMS_BLOCK], a[:, lo:lo + NMS_BLOCK],
                                       bt[:, :, :lo + NMS_BLOCK]).amin(-1)
                         for lo in range(0, t, NMS_BLOCK)], 1)             # (m, t)
    is_mode = nearest >= r2 - sq                                           # (m, t)
    floor = vals[0] * float(s.min_relative_heat)                           # (m,)
    ok = is_mode & (vals.T >= floor[:, None]) & (vals.T >= 0)              # (m, t)
    # the first n_candidates modes of each keypoint, in order of heat
    rank = ok.cumsum(1) - 1
    take = ok & (rank < int(s.n_candidates))
    k_max = int(s.n_candidates)
    picks = torch.full((m, k_max), -1, dtype=torch.long)
    pick_vals = torch.zeros(m, k_max, dtype=vals.dtype)
    jj, ii = torch.nonzero(take, as_tuple=True)
    picks[jj, rank[jj, ii]] = rows[ii, jj]
    pick_vals[jj, rank[jj, ii]] = vals[ii, jj]
    cols = torch.arange(m)
    valid = picks >= 0
    # refine every candidate at once: heat-weighted mean of its channel within radius
    flat = picks.clamp_min(0).reshape(-1)                                  # (m*K,)
    chan = cols.repeat_interleave(picks.shape[1])
    centre = p[flat]                                                       # (mK, 3)
    # |c|^2 - 2 c.p + |p|^2 as one matrix product of [c, 1, |c|^2] and [-2 p, |p|^2, 1]:
    # ~10x faster than differences, but in float32 its error (~1e-7 m^2) can put a point
    # that lies micrometres from the 3 cm ball's edge on the other side of it than
    # `refined` puts it, and with a dozen points in a ball (KPConv's sparse cells) one
    # point moves the mean by millimetres. So it only shortlists the pairs within the
    # ball plus that error; those are kept by the exact differences `refined` uses.
    c_aug = torch.cat([centre, torch.ones(len(centre), 1), centre.square().sum(1, keepdim=True)], 1)
    p_aug = torch.cat([p * -2.0, p.square().sum(1, keepdim=True), torch.ones(n, 1)], 1)
    d2 = c_aug @ p_aug.T                                                   # (mK, n)
    # a ball holds a few hundred of the n points: sum over those pairs only, looked for
    # among the points near some centre (the same pairs in the same order, ~3x cheaper)
    ball2 = float(s.radius) ** 2
    near = (d2.amin(0) <= ball2 + BALL_SLACK).nonzero().squeeze(1)
    ci, pi = torch.nonzero(d2[:, near] <= ball2 + BALL_SLACK, as_tuple=True)
    pi = near[pi]
    inside = (p[pi] - centre[ci]).square().sum(-1) <= ball2
    ci, pi = ci[inside], pi[inside]
    w = h[pi, chan[ci]]
    tot = torch.zeros(len(centre), dtype=h.dtype).index_add_(0, ci, w)
    acc = torch.zeros(len(centre), 3, dtype=p.dtype).index_add_(0, ci, w.unsqueeze(1) * p[pi])
    mean = acc / tot.clamp_min(1e-12).unsqueeze(-1)
    refined = torch.where((tot > 0).unsqueeze(-1), mean, centre).reshape(m, -1, 3)
    # each keypoint's valid candidates: the flat (row-major) selection cut at the counts
    keep = valid.numpy()
    cut = np.cumsum(keep.sum(1))[:-1]
    split = lambda a: np.split(a[keep], cut)
    return Candidates(split(refined.double().numpy()), split(picks.numpy()),
                      split(unary_cost(pick_vals.double().numpy())), peak=vals[0].double().numpy())


def search(cands: Candidates, model: ShapeModel, s: DecoderSettings) -> Decoded:
    """The exact minimum-energy configuration over the candidates (branch and bound)."""
    m = model.m
    if len(cands.positions) != m:
        raise SemkpError(f"shape decoder: {len(cands.positions)} keypoint channels, the shape "
                         f"model has {m}")
    miss_cost = -np.log(float(s.missing_heat))
    # option o of keypoint j: o < k_j a candidate, o == k_j placed
    sizes = [len(u) + 1 for u in cands.unary]
    unary_opts = [np.append(u, miss_cost) for u in cands.unary]
    grid = np.zeros(sizes)
    for j, u in enumerate(unary_opts):
        grid = grid + u.reshape([-1 if i == j else 1 for i in range(m)])
    flat = grid.reshape(-1)
    # the argmax configuration's energy bounds the best from above: only configurations
    # whose unary sum lies below it can win, and only those are sorted and scored
    first = np.zeros((1, m), dtype=np.int64)
    e0, X0, d20 = _score(first, flat[:1], cands, model, s, sizes)
    best_e, best = float(e0[0]), (first[0], X0[0], float(d20[0]))
    evaluated = 1
    one_placed = _one_placed_mask(sizes)
    open_ = (flat < best_e) & one_placed
    open_[0] = False
    while True:
        todo = np.flatnonzero(open_)
        if len(todo) == 0:
            break  # every configuration left has a lower bound above the best energy
        if len(todo) > CHUNK:  # the CHUNK lowest bounds first, unsorted among themselves
            todo = todo[np.argpartition(flat[todo], CHUNK)[:CHUNK]]
        open_[todo] = False
        codes = np.stack(np.unravel_index(todo, sizes), 1)                # (C, m)
        e, X, d2 = _score(codes, flat[todo], cands, model, s, sizes)
        evaluated += len(e)
        i = int(np.argmin(e))
        if e[i] < best_e:
            best_e, best = float(e[i]), (codes[i], X[i], float(d2[i]))
            open_ &= flat < best_e
    code, X, d2 = best
    # the chosen points' places, moved together towards the herd's shape by as much as
    # their error allows (d2 and the energy stay the searched configuration's: the
    # plausibility scores what the heat and the shape model agreed on)
    X = model.map_refine(X, float(s.shape_refine))
    placed = code == np.asarray(sizes) - 1
    index = np.array([-1 if placed[j] else int(cands.index[j][code[j]]) for j in range(m)])
    return Decoded(keypoints=X, index=index, placed=placed, d2=d2, energy=best_e, evaluated=evaluated)


def _one_placed_mask(sizes: list) -> np.ndarray:
    """(prod sizes,) bool: configurations with at most one placed keypoint (the last
    option of each keypoint)."""
    count = np.zeros(sizes, dtype=np.int8)
    m = len(sizes)
    for j, k in enumerate(sizes):
        last = np.zeros(k, dtype=np.int8)
        last[-1] = 1
        count = count + last.reshape([-1 if i == j else 1 for i in range(m)])
    return (count <= 1).reshape(-1)


def _score(codes: np.ndarray, lower: np.ndarray, cands: Candidates, model: ShapeModel,
           s: DecoderSettings, sizes: list):
    """Energies of configurations `codes` (C, m): (energy (C,), X (C, m, 3), d2 (C,))."""
    C, m = codes.shape
    X = np.zeros((C, m, 3))
    placed_col = np.full(C, -1)
    for j in range(m):  # a loop over keypoints (m = 6), vectorised over configurations
        is_placed = codes[:, j] == sizes[j] - 1
        placed_col[is_placed] = j
        if sizes[j] > 1:
            X[~is_placed, j] = cands.positions[j][codes[~is_placed, j]]
    for j in range(m):
        rows = placed_col == j
        if rows.any():
            X[rows, j] = model.place_missing(X[rows], j)
    d2 = model.d2(X, 0)
    return lower + float(s.weight) * 0.5 * d2, X, d2


def configuration_energy(heat_at: np.ndarray, d2: float, s: DecoderSettings) -> float:
    """The decoder's energy of a configuration that was not searched (argmax, refined):
    heat_at (m,) the heat each keypoint's point has in its channel (the peak heat for
    argmax), d2 its shape term. sum_j unary_cost(heat_j) + weight * d2 / 2."""
    return float(unary_cost(heat_at).sum() + float(s.weight) * 0.5 * float(d2))


def decode_scan(heat: torch.Tensor, points: torch.Tensor, model: ShapeModel,
                settings: DecoderSettings, camera=None) -> Decoded:
    """heat (n, m), points (n, 3) of one scan -> Decoded: the searched configuration,
    each keypoint the search chose a heat mode for fitted to its heat (`heat_fit`), then
    all moved together by the joint refinement (`shape_refine`). camera (n,): the camera
    id of each point, for the missing-camera reading (None: no reading)."""
    cands = find_candidates(heat, points, settings)
    missing, loss = settings.read_cameras(camera)
    if loss is not None and loss.shape[0] != heat.shape[1]:
        raise SemkpError(f"shape decoder: camera_share has {loss.shape[0]} keypoints, the heat {heat.shape[1]}")
    if not settings.heat_fit > 0 and loss is None:
        return replace(search(cands, model, settings), missing_cameras=missing)
    d = search(cands, model, replace(settings, shape_refine=0.0))
    X = d.keypoints
    # in a hole the local fit is pulled to the rim, the free peak is not: a keypoint that
    # lost missing_free of its points takes the free fit. A blend already holds its share
    # of it; replacing the blend cost KPConv's occluded keypoint +0.06 cm (docs/shape.md)
    free = None if loss is None else (loss >= float(settings.missing_free)) & ~np.asarray(d.placed, bool)
    with_free = settings.heat_fit > 0 and settings.heat_fit_peak != "blend" and free is not None and free.any()
    if settings.heat_fit > 0:
        X = fit_searched(heat, points, d.keypoints, d.placed, settings.heat_fit, settings.heat_fit_peak,
                         settings.support_ref, settings.hole_support, settings.heat_fit_share, with_free)
        X = np.where(free[:, None], X[1], X[0]) if with_free else X
    weights = settings.refine_weights(loss)
    return replace(d, keypoints=model.map_refine(X, float(settings.shape_refine), weights=weights),
                   missing_cameras=missing)


def fit_searched(heat: torch.Tensor, points: torch.Tensor, keypoints: np.ndarray,
                 placed: np.ndarray, radius: float, peak: str = "local", support_ref=None,
                 hole_support: float = HOLE_SUPPORT, share: float = 0.0, with_free: bool = False):
    """The searched keypoints (m, 3) metres, each fitted to its heat within `radius`
    (semkp.shape.heat_fit; peak, support_ref, hole_support and share as it takes them)
    but a placed one (it has no heat to fit) -> (m, 3); with_free: (that, the free-peak
    fit), from one selection of points."""
    start = torch.from_numpy(np.asarray(keypoints, np.float64))[None]
    out = fit_keypoints(heat[None], points[None], start, float(radius), peak=peak, support_ref=support_ref,
                        hole_support=hole_support, share=share, with_free=with_free)
    keep = np.asarray(placed, bool)[:, None]
    fits = [np.where(keep, keypoints, X[0].numpy()) for X in (out if with_free else (out,))]
    return tuple(fits) if with_free else fits[0]


@dataclass
class ShapeDecoder:
    """A shape model with its decoder settings: what `method=shape` needs."""

    model: ShapeModel
    settings: DecoderSettings

    def decode(self, heat: torch.Tensor, points: torch.Tensor,
               radius: float | None = None, camera=None) -> list[Decoded]:
        """heat (B, n, m), points (B, n, 3) -> one Decoded per scan. `radius` (metres)
        overrides the stored refinement radius (a command's radius=). camera (B, n): each
        point's camera id (tensor or array; None: no missing-camera reading)."""
        s = self.settings if radius is None else replace(self.settings, radius=float(radius))
        cams = camera_rows(camera, heat.shape[0])
        with torch.no_grad():
            h, p = heat.detach().float().cpu(), points.detach().float().cpu()
            return [decode_scan(h[b], p[b], self.model, s, cams[b]) for b in range(h.shape[0])]

    def keypoints(self, heat: torch.Tensor, points: torch.Tensor,
                  radius: float | None = None, camera=None) -> torch.Tensor:
        """heat (B, n, m), points (B, n, 3) -> keypoints (B, m, 3) on points' device
        (camera (B, n) as decode)."""
        out = np.stack([d.keypoints for d in self.decode(heat, points, radius, camera)])
        return torch.from_numpy(out).to(device=points.device, dtype=points.dtype)

    def score(self, keypoints: np.ndarray, heat_at: np.ndarray) -> tuple[float, float]:
        """(energy, d2) of a configuration another extraction chose: keypoints (m, 3)
        metres, heat_at (m,) the heat of each keypoint's point (argmax and refined: the
        peak heat). Comparable with Decoded.energy / Decoded.d2."""
        d2 = float(self.model.d2(np.asarray(keypoints, np.float64)))
        return configuration_energy(heat_at, d2, self.settings), d2

    def to_meta(self) -> dict:
        return {"model": self.model.to_meta(), "settings": self.settings.to_meta()}

    @classmethod
    def from_meta(cls, meta: dict) -> "ShapeDecoder":
        if not isinstance(meta, dict) or "model" not in meta or "settings" not in meta:
            raise SemkpError("checkpoint meta: shape_decoder without its model and settings")
        return cls(ShapeModel.from_meta(meta["model"]), DecoderSettings.from_meta(meta["settings"]))
