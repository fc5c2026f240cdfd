"""Fitting the shape decoder: the shape model on annotations, its knobs on validation scans.

- `configurations_of(files)`: the annotated keypoints (N, m, 3) of preprocessed scans;
- `read_annotation_folder(folder)`: of a folder of annotation CSVs (a user's real ones),
  skipping unreadable files with one line each;
- `choose_settings(configurations, perm, scans)`: the shape model's floor (the network's
  own error on the validation scans) and the decoder's `weight` and `missing_heat` (the
  smallest weight whose validation RMSE is within TOLERANCE of the best one: the shape
  term only as strong as the validation scans ask for; at it, the cheapest placement
  within TOLERANCE), then the joint refinement's `shape_refine` the same way (unless
  switched off), the heat fit's radius at it, and optionally `shape_refine` again on the
  fitted keypoints (the lost keypoint's weight scaled to keep its variance).
  Never a test set.
- `fit_decoder(...)`: both, for a network, annotations and a validation loader
  (training's last step, and `python -m semkp.shape` for an existing checkpoint), and
  the rig's camera table for the missing-camera reading (semkp.shape.cameras) from the
  same validation scans.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np
import torch
from lightning.fabric.utilities.apply_func import move_data_to_device

from semkp import io
from semkp.errors import SemkpError
from semkp.shape.cameras import fit_shares
from semkp.shape.decode import ShapeDecoder, find_candidates, fit_searched, search
from semkp.shape.settings import DecoderSettings
from semkp.shape.heat_fit import support_counts
from semkp.shape.model import ShapeModel

#: Shape weights tried on the validation scans. One: a validation split drawn from the
#: training herd cannot see what a strong prior costs on an animal unlike that herd. Over
#: {0, 0.1, 0.3, 1} the validation split chose 0, 0.1, 0.3 or 1 from checkpoint to
#: checkpoint (27 scans: noise), while on the transfer benchmark's 20 out-of-distribution
#: collections 0.1 had the lowest mean RMSE for all eight PointNet++ checkpoints measured
#: and all four v5 ones with mirror averaging, and was within 0.015 cm of 0 for KPConv on
#: the single pass (docs/shape.md; a pre-registered test,
#: experiments/shape_decoder/preregistered_2026-12-22.md, sixth). The validation split
#: still chooses the placement heat and sets the floor.
WEIGHTS = (0.1,)
#: Heats a placed keypoint is charged as (-log: 9.2, 6.9, 4.6, 3.0).
MISSING_HEATS = (1e-4, 1e-3, 1e-2, 0.05)
#: Error variances (m^2 per coordinate) of the searched keypoints tried for the joint
#: refinement (DecoderSettings.shape_refine) unless switched off (`model.shape_refine=false`
#: in training, `refine=false` for python -m semkp.shape), after weight and
#: placement are chosen: the smallest within TOLERANCE of the best. 1e-3 is (3.2 cm)^2,
#: about the network's own error per coordinate. On by default since the ninth
#: pre-registered test (experiments/shape_decoder/preregistered_2026-12-22.md), with
#: BUILD_SIGMA: alone (eighth) it pulled builds unlike the herd towards it.
SHAPE_REFINE_GRID = (0.0, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3)
#: Radii (m) of the heat fit (DecoderSettings.heat_fit) tried on validation unless switched
#: off (`model.shape_fit=false` in training, `fit=false` for python -m semkp.shape), at
#: the joint refinement's variance chosen before it: the smallest radius within TOLERANCE
#: of the best validation RMSE. 0 is off. On two models' validation scans 0.15-0.25 m
#: did best, 0.1 gained two thirds of that (experiments/heat_fit/).
HEAT_FIT_GRID = (0.0, 0.1, 0.15, 0.2, 0.25, 0.3)
#: Shares of the free-peak fit tried on validation with the peak "blend" (DecoderSettings.
#: heat_fit_share: x = (1 - share) x_local + share x_free), at the radius chosen with the
#: local fit: the lowest clean validation RMSE (ties: the smaller share). On two models'
#: validation scans 0.5 (KPConv) and 0.25 (PointNet++) were lowest
#: (experiments/heat_fit/README.md, "The two fits blended").
SHARE_GRID = (0.0, 0.25, 0.5, 0.75, 1.0)
#: The shape model's build widening by default (ShapeModel.fit's build_sigma): the sd of
#: the per-axis scale the network is trained to expect (aug=all's scale.sigma), so the
#: prior charges a wider, deeper or longer animal no more than that augmentation says.
#: Adopted by the ninth pre-registered test: the bundled PointNet++'s and KPConv's mean
#: transfer RMSE 4.756 -> 4.220 and 4.318 -> 3.830 cm, no collection worse.
BUILD_SIGMA = 0.1
#: The weakest weight (and at it the cheapest placement) within this share of the best
#: validation RMSE is chosen.
TOLERANCE = 0.01
#: The floor (the shape model's isotropic sd, in the mean shape's unit) from the network's
#: own error on the validation scans, clipped to this range.
FLOOR_RANGE = (0.01, 0.08)


def check_weight(value) -> float:
    """A command's `weight=` (the shape weight, instead of WEIGHTS' grid) -> float;
    SemkpError unless a number >= 0."""
    try:
        w = float(value)
    except (TypeError, ValueError):
        w = float("nan")
    if not w >= 0:
        raise SemkpError(f"shape decoder: weight = {value}: expected a number >= 0")
    return w


def configurations_of(files: Sequence[Path]) -> np.ndarray:
    """Annotated keypoints (N, m, 3) metres of preprocessed scans (npz)."""
    if not files:
        raise SemkpError("shape model: no annotated scans to fit it on")
    return np.stack([io.read_npz(f).keypoints for f in files]).astype(np.float64)


def read_annotation_folder(folder: str | Path, m: int, log: Callable[[str], None] = print) -> np.ndarray:
    """Keypoints (N, m, 3) of every CSV in `folder` (or in `folder`/annotations): a bad
    file gets one line naming it and is left out; SemkpError when none is readable."""
    folder = Path(folder)
    if (folder / io.ANNOTATIONS).is_dir():
        folder = folder / io.ANNOTATIONS
    if not folder.is_dir():
        raise SemkpError("annotation folder not found", folder)
    out = []
    for f in sorted(folder.glob("*.csv")):
        try:
            out.append(io.read_annotations(f, m))
        except SemkpError as e:
            log(f"skipped: {e}")
    if not out:
        raise SemkpError("no readable annotation CSV", folder)
    return np.stack(out).astype(np.float64)


def without_held_out(configurations: np.ndarray, held_out: np.ndarray, atol: float = 1e-6) -> tuple[np.ndarray, int]:
    """configurations (N, m, 3) less every one equal (within atol metres per coordinate)
    to one of held_out (K, m, 3): the validation scans' own annotations, which a folder
    holding the whole training cohort contains (the decoder's knobs are chosen on those
    scans, so a shape model fitted on them would know their answers) -> (the rest, how
    many were left out). SemkpError when none is left."""
    if len(held_out) == 0 or len(configurations) == 0:
        return configurations, 0
    diff = np.abs(configurations[:, None] - held_out[None]).max(axis=(2, 3))      # (N, K)
    same = (diff <= atol).any(axis=1)
    if same.all():
        raise SemkpError("shape model: every annotation of the folder is one of the validation scans'")
    return configurations[~same], int(same.sum())


def check_hit_first(after_fit: bool, hit_first: bool, names=("refine_after_fit", "refine_hit_first")) -> None:
    """Refuse keeping the first tau for the hit keypoints (`hit_first`) without a tau
    chosen after the fit (`after_fit`): choose_settings would ignore it. `names`: the two
    options as the caller's config spells them, for the one-line message."""
    if hit_first and not after_fit:
        raise SemkpError(f"{names[1]}=true needs {names[0]}=true (it keeps the first tau for the hit "
                         "keypoints of a tau chosen after the fit)")


def rmse_cm(pred: np.ndarray, true: np.ndarray) -> float:
    """pred, true (N, m, 3) metres -> RMSE over all keypoints, centimetres."""
    return float(np.sqrt(np.mean(np.sum((pred - true) ** 2, -1))) * 100.0)


def choose_settings(configurations: np.ndarray, flip_permutation, scans: Iterable[tuple],
                    base: DecoderSettings | None = None, floor: float | None = None,
                    weights: Sequence[float] = WEIGHTS, missing_heats: Sequence[float] = MISSING_HEATS,
                    tolerance: float = TOLERANCE, shape_refines: Sequence[float] = SHAPE_REFINE_GRID,
                    build_sigma: float = BUILD_SIGMA, heat_fits: Sequence[float] = HEAT_FIT_GRID,
                    share_grid: Sequence[float] = SHARE_GRID, refine_after_fit: bool = False,
                    refine_hit_first: bool = False):
    """Fit the shape model and choose the decoder's knobs on validation scans.

    configurations (N, m, 3) metres: the annotations the shape model is fitted on.
    scans: (heat (n, m) tensor, points (n, 3) tensor, keypoints (m, 3) metres[, more])
    of the validation split (heats_of's camera ids may follow; they are not used here). `floor` None: the network's own error, the RMS per coordinate of
    the refined keypoints on these scans over the herd's size (a keypoint off by the
    network's usual error costs no more than the herd's spread says), clipped to
    FLOOR_RANGE. Then every (weight, missing_heat) is scored; the chosen one is the
    weakest weight whose validation RMSE is within `tolerance` of the best, with the
    cheapest placement that stays within it; at those, the smallest `shape_refine`
    within `tolerance` of its best; at that, the smallest of `heat_fits` (the heat fit's
    radius) within `tolerance` of its best (with the peaks "hole" and "blend": at the
    local peak, then each keypoint's reference support at that radius, or the share of
    the free-peak fit of SHARE_GRID with the lowest validation RMSE); with
    `refine_after_fit`, then `shape_refine` again, the smallest within `tolerance` of its
    best on the fitted keypoints, with `missing_weight` scaled by the new tau over the
    first (a keypoint the missing-camera reading leaves to the shape model keeps its
    variance; experiments/tau_after_fit/); with `refine_hit_first` too, a keypoint the
    reading reads as hit (`missing_free`) keeps the first tau's variance as well
    (`missing_hit_weight` = the new tau over the first; experiments/tau_hit_first/). `build_sigma` widens the shape model's covariance by a
    per-axis scale of that sd (ShapeModel.fit; 0: the herd's own covariance). Returns (ShapeModel,
    DecoderSettings, report)."""
    base = (base or DecoderSettings()).check()
    cands, truth, clouds = [], [], []
    for heat, points, keypoints, *_ in scans:
        cands.append(find_candidates(heat, points, base))
        truth.append(np.asarray(keypoints, np.float64))
        clouds.append((heat, points))
    if not cands:
        raise SemkpError("shape decoder: no validation scans to choose its weight on")
    truth = np.stack(truth)
    size = float(np.median(np.linalg.norm(configurations - configurations.mean(1, keepdims=True), axis=(1, 2))))
    refined = np.stack([np.stack([c.positions[j][0] for j in range(len(c.positions))]) for c in cands])
    net_sd = float(np.sqrt(np.mean((refined - truth) ** 2)))           # metres per coordinate
    if floor is None:
        floor = float(np.clip(net_sd / size, *FLOOR_RANGE))
    model = ShapeModel.fit(configurations, flip_permutation, floor=floor, build_sigma=build_sigma)
    table, searched = {}, {}   # validation RMSE and the searched keypoints per setting
    for w in weights:
        for mh in (missing_heats if w > 0 else missing_heats[:1]):
            s = replace(base, weight=float(w), missing_heat=float(mh), shape_refine=0.0, heat_fit=0.0)
            searched[(float(w), float(mh))] = [search(c, model, s) for c in cands]
            table[(float(w), float(mh))] = rmse_cm(np.stack([d.keypoints for d in searched[(float(w), float(mh))]]), truth)
    best = min(table.values())
    # the smallest weight validation cannot tell from the best (a stronger prior than
    # validation asks for pulls unusual animals towards the training herd: head_lowered's
    # neck 5 -> 23 cm at weight 0.3); at it, the cheapest placement validation allows
    # (complete scans seldom place; a keypoint whose cameras are missing is placed)
    ok = [(w, mh) for (w, mh), r in table.items() if r <= best * (1.0 + tolerance)]
    w_min = min(w for w, _ in ok)
    chosen = (w_min, max(mh for w, mh in ok if w == w_min))
    settings = replace(base, weight=chosen[0], missing_heat=chosen[1])
    # the joint refinement's variance first, on the searched keypoints as they are (a
    # keypoint whose heat is wrong needs the pull of the others that this tau gives; the
    # fit makes the right ones surer, and a tau chosen after it on clean scans is too
    # small for the wrong ones: a lost lower row's leg tops +2.3-2.6 cm on KPConv's test
    # faults, the tenth pre-registered test); then the heat fit's radius at that tau
    searched_X = np.stack([d.keypoints for d in searched[chosen]])
    by_tau = {float(t): rmse_cm(model.map_refine(searched_X, float(t)), truth) for t in shape_refines}
    best_tau = min(by_tau.values())
    tau = min(t for t, r in by_tau.items() if r <= best_tau * (1.0 + tolerance))
    # the radius with the peak mode asked for, but "hole" and "blend" with the local peak:
    # the reference counts and the share are read at the chosen radius, so come after it
    peak = "local" if base.heat_fit_peak in ("hole", "blend") else base.heat_fit_peak
    by_radius, fitted = {}, {}
    for radius in heat_fits:
        fitted[float(radius)] = X = np.stack([
            fit_searched(h, p, d.keypoints, d.placed, float(radius), peak) if radius > 0
            else d.keypoints for (h, p), d in zip(clouds, searched[chosen])])
        by_radius[float(radius)] = rmse_cm(model.map_refine(X, tau), truth)
    best_radius = min(by_radius.values())
    radius = min(r for r, v in by_radius.items() if v <= best_radius * (1.0 + tolerance))
    settings = replace(settings, shape_refine=tau, heat_fit=radius)
    hole_rmse = None
    X_fit = fitted[radius]   # the fitted keypoints as the chosen peak reads them
    if base.heat_fit_peak == "hole" and radius > 0:
        # each keypoint's reference support: the median over the clean validation scans of
        # the points around its fitted place (a hole is read against it)
        counts = np.stack([support_counts(p[None], torch.from_numpy(X)[None])[0].numpy()
                           for (_, p), X in zip(clouds, fitted[radius])])          # (N, m)
        settings = replace(settings, support_ref=[float(c) for c in np.maximum(np.median(counts, 0), 1.0)])
        X = np.stack([fit_searched(h, p, d.keypoints, d.placed, radius, "hole", settings.support_ref,
                                   settings.hole_support) for (h, p), d in zip(clouds, searched[chosen])])
        hole_rmse = rmse_cm(model.map_refine(X, tau), truth)
        X_fit = X
    by_share = None
    if base.heat_fit_peak == "blend" and radius > 0:
        # both fits once (fit_keypoints blends only where the free fit succeeds: share 1
        # of the blend is the free fit there, the local one elsewhere), each share a mix
        free = np.stack([fit_searched(h, p, d.keypoints, d.placed, radius, "blend", share=1.0)
                         for (h, p), d in zip(clouds, searched[chosen])])
        local = fitted[radius]
        by_share = {float(a): rmse_cm(model.map_refine((1.0 - a) * local + a * free, tau), truth)
                    for a in share_grid}
        best_share = min(by_share.values())
        settings = replace(settings, heat_fit_share=min(a for a, v in by_share.items() if v == best_share))
        X_fit = (1.0 - settings.heat_fit_share) * local + settings.heat_fit_share * free
    # refine_after_fit: tau again, on the fitted keypoints. They are surer than the
    # searched modes tau was chosen on, and that tau pulls them too hard (KPConv's recipe:
    # validation 2.10 cm without the refinement, 2.38 with it; experiments/tau_after_fit/).
    # A keypoint the missing-camera reading leaves to the shape model keeps its variance
    # (tau_first / missing_weight): its weight scales with tau, the pull the thirteenth
    # test kept tau_first for
    by_tau_after = {float(t): rmse_cm(model.map_refine(X_fit, float(t)), truth) for t in shape_refines}
    # among the positive taus: 0 switches the refinement off for every keypoint, the lost
    # and hit ones too, whose weights (tau_after / tau_first) would then be 0
    positive = {t: r for t, r in by_tau_after.items() if t > 0} or by_tau_after
    best_after = min(positive.values())
    tau_after = min(t for t, r in positive.items() if r <= best_after * (1.0 + tolerance))
    if refine_after_fit and tau > 0:   # then the grid has a positive tau, and so tau_after > 0
        settings = replace(settings, shape_refine=tau_after,
                           missing_weight=min(1.0, float(base.missing_weight) * tau_after / tau),
                           missing_hit_weight=min(1.0, tau_after / tau) if refine_hit_first else 1.0)
    report = {"n_val_scans": len(cands), "floor": model.floor, "network_sd_m": net_sd,
              "val_rmse_cm": {f"w={w:g},missing={mh:g}": r for (w, mh), r in table.items()},
              "weight": chosen[0], "missing_heat": chosen[1], "tolerance": tolerance,
              "val_rmse_cm_by_shape_refine": {f"{t:g}": r for t, r in by_tau.items()},
              "shape_refine_first": tau, "shape_refine": settings.shape_refine,
              "refine_after_fit": bool(refine_after_fit),
              "val_rmse_cm_by_shape_refine_after_fit": {f"{t:g}": r for t, r in by_tau_after.items()},
              "missing_weight": settings.missing_weight, "refine_hit_first": bool(refine_hit_first),
              "missing_hit_weight": settings.missing_hit_weight, "build_sigma": model.build_sigma,
              "val_rmse_cm_by_heat_fit": {f"{r:g}": v for r, v in by_radius.items()},
              "heat_fit": radius, "heat_fit_peak": settings.heat_fit_peak,
              "n_fit": model.n_fit}
    if hole_rmse is not None:
        report.update(support_ref=settings.support_ref, hole_support=settings.hole_support,
                      val_rmse_cm_hole=hole_rmse)
    if by_share is not None:
        report.update(val_rmse_cm_by_share={f"{a:g}": v for a, v in by_share.items()},
                      heat_fit_share=settings.heat_fit_share)
    return model, settings, report


@torch.inference_mode()
def heats_of(net: torch.nn.Module, loader, device: torch.device | str = "cpu",
             flip_permutation=None, mirror: bool = False) -> list[tuple]:
    """Run `net` (eval mode) over a loader of semkp.data batches -> per scan (heat (n, m),
    points (n, 3), keypoints (m, 3) numpy, camera (n,) numpy ids), on the CPU. With `mirror` (and the schema's
    flip permutation) each heat is averaged with the mirrored scan's, as inference
    decodes it (semkp.models.mirror): the decoder is fitted on the heats it will see."""
    from semkp.models.mirror import network_heat
    was_training = net.training
    net.eval()
    out = []
    try:
        for batch in loader:
            pts = batch["points"].to(device)
            nbrs = batch.get("nbrs") or None
            if nbrs is not None:
                nbrs = move_data_to_device(nbrs, device)
            h = network_heat(net, pts, nbrs, flip_permutation, mirror).float().cpu()
            for b in range(h.shape[0]):
                out.append((h[b], batch["points"][b].float().cpu(), batch["keypoints"][b].double().numpy(),
                            batch["camera"][b].cpu().numpy()))
    finally:
        net.train(was_training)
    return out


def fit_decoder(net: torch.nn.Module, configurations: np.ndarray, val_loader, flip_permutation,
                device="cpu", floor: float | None = None, base: DecoderSettings | None = None,
                mirror: bool = True, refine: bool = True, build_sigma: float = BUILD_SIGMA,
                heat_fit: bool = True, weights: Sequence[float] = WEIGHTS, cameras: bool = True,
                refine_after_fit: bool = False, refine_hit_first: bool = False):
    """The shape model of `configurations` (N, m, 3) metres (the training split's
    annotations, `configurations_of`, or a user's, `read_annotation_folder`) and the
    decoder settings chosen on the validation loader's scans (heats mirror-averaged
    unless `mirror` is off; the joint refinement's variance too with `refine`, and the
    heat fit's radius with `heat_fit`, and the variance again after it with
    `refine_after_fit`, a hit keypoint keeping the first with `refine_hit_first`; the
    covariance widened by a per-axis scale of sd `build_sigma`; the shape weights tried:
    `weights`, WEIGHTS by default); with `cameras`, the rig's camera table of the
    missing-camera reading from the same (clean) validation scans (semkp.shape.cameras;
    none when their points carry no camera ids)
    -> (ShapeDecoder, report dict; report["mirror"] says which)."""
    heats = heats_of(net, val_loader, device, flip_permutation, mirror)
    model, settings, report = choose_settings(configurations, flip_permutation, heats, base, floor,
                                              weights=weights,
                                              shape_refines=SHAPE_REFINE_GRID if refine else (0.0,),
                                              build_sigma=build_sigma,
                                              heat_fits=HEAT_FIT_GRID if heat_fit else (0.0,),
                                              refine_after_fit=refine_after_fit,
                                              refine_hit_first=refine_hit_first)
    report["mirror"] = bool(mirror)
    table = fit_shares((p.numpy(), c, k) for _, p, k, c in heats) if cameras else None
    if table is not None:
        settings = replace(settings, camera_ids=table[0], camera_share=table[1]).check()
    report["camera_ids"] = None if table is None else table[0]
    return ShapeDecoder(model, settings), report
