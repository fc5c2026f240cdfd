"""From predicted heat to keypoints and their confidence (vectorised torch).

    heat (B, n, m) in [0, 1], points (B, n, 3) metres
      -> keypoints (B, m, 3) metres, confidence (B, m), peak index (B, m)

Three extractions:
  * `argmax` (the paper, Sec. III-B): keypoint j is the point of highest heat in
    channel j; it is always a point of the cloud.
  * `refined`: the heat-weighted mean of the points within `radius` of that peak, so a
    keypoint is not bound to the one point that happens to be hottest (the heat is
    smooth over several centimetres while the spacing is ~7 mm, and one noisy point can
    win the argmax). The mean of points on a curved surface lies slightly inside it.

Measured (semkp.inference.evaluate; PointNet++ width 0.5 trained 60 epochs on 43 synthetic scans of
4096 points, no augmentation, 6.1 cm test RMSE): refined at 3 cm gives RMSE 5.99 vs
6.10 cm on the 16 test scans (96 keypoints; 44 better, 32 worse; Wilcoxon p = 0.045)
and 6.24 vs 6.40 cm on the 5 validation scans; 2 cm: 6.06 / 6.26; 5 cm: 5.97 / 6.02.
So `refined` (3 cm) is the default of predict and evaluate when a checkpoint carries no
shape model.
  * `shape` (semkp.shape): the configuration of heat modes, one per keypoint, that is both
    hot and forms an animal under the checkpoint's keypoint shape model (a keypoint with
    no heat support placed from the others), each refined as `refined` refines the
    argmax. It needs the checkpoint's decoder (`decoder=`); `auto` (the commands'
    default) is `shape` where the checkpoint has one, else `refined`.

Confidence is the peak predicted heat of each channel, clamped to [0, 1]: the paper
reads it as an uncertainty measure (with camera dropout in training the peak of a
poorly seen keypoint drops from 0.79 to 0.45).
"""
from __future__ import annotations

import torch

from semkp.errors import SemkpError

METHODS = ("argmax", "refined", "shape")
#: What a command's `method=` takes: a METHOD, or `auto` (resolve_method).
METHOD_CHOICES = METHODS + ("auto",)

#: Default radius of `refined` (metres): a few point spacings (6.6 mm median at 20000
#: points), well inside the spacing of any two keypoints (>= 0.48 m).
DEFAULT_RADIUS = 0.03

__all__ = ["METHODS", "METHOD_CHOICES", "resolve_method", "DEFAULT_RADIUS", "peak_index", "confidence", "argmax_keypoints",
           "refined_keypoints", "extract_keypoints"]



def argmax_keypoints(heat: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """heat (B, n, m), points (B, n, 3) -> coordinates (B, m, 3) of each channel's argmax."""
    idx = heat.argmax(dim=1)                                          # (B, m)
    return torch.gather(points, 1, idx.unsqueeze(-1).expand(-1, -1, 3))

def peak_index(heat: torch.Tensor) -> torch.Tensor:
    """heat (B, n, m) -> (B, m) int64, the row of each channel's highest heat."""
    return heat.argmax(dim=1)


def confidence(heat: torch.Tensor) -> torch.Tensor:
    """heat (B, n, m) -> (B, m): each channel's peak heat, clamped to [0, 1]
    (an output activation other than sigmoid may leave that range)."""
    return heat.amax(dim=1).clamp(0.0, 1.0)


def refined_keypoints(heat: torch.Tensor, points: torch.Tensor,
                      radius: float = DEFAULT_RADIUS) -> torch.Tensor:
    """Heat-weighted mean of the points within `radius` (metres) of each channel's peak.

    heat (B, n, m), points (B, n, 3) -> (B, m, 3). Weights are the heat clamped at 0;
    the peak itself is always inside its ball, so a channel falls back to the argmax
    point only when its peak heat is not positive.
    """
    peak = argmax_keypoints(heat, points)                                 # (B, m, 3)
    # (B, n, m) squared distances by explicit differences: cdist's matrix-product path
    # loses the millimetres that matter here. B*n*m*3 floats: 1.4 MB at 20000 x 6.
    d2 = (points.unsqueeze(2) - peak.unsqueeze(1)).square().sum(-1)
    w = heat.clamp_min(0) * (d2 <= radius * radius).to(heat.dtype)
    total = w.sum(dim=1)                                                  # (B, m)
    mean = torch.einsum("bnm,bnc->bmc", w, points.to(heat.dtype)) / total.clamp_min(1e-12).unsqueeze(-1)
    return torch.where((total > 0).unsqueeze(-1), mean.to(points.dtype), peak)


def resolve_method(method: str, decoder=None) -> str:
    """A `method=` value (METHOD_CHOICES) -> one of METHODS: `auto` is `shape` when a
    shape decoder is at hand (the checkpoint carries one), else `refined`. SemkpError on
    an unknown name, or `shape` without a decoder."""
    method = str(method)
    if method == "auto":
        return "shape" if decoder is not None else "refined"
    if method not in METHODS:
        raise SemkpError(f"keypoint method '{method}': expected one of {', '.join(METHOD_CHOICES)}")
    if method == "shape" and decoder is None:
        raise SemkpError("method=shape: the checkpoint carries no keypoint shape model (train "
                         "it with semkp.train, or add one: python -m semkp.shape ckpt=PATH)")
    return method


def extract_keypoints(heat: torch.Tensor, points: torch.Tensor, method: str = "argmax",
                      radius: float = DEFAULT_RADIUS, decoder=None, camera=None) -> torch.Tensor:
    """heat (B, n, m), points (B, n, 3) -> keypoints (B, m, 3) by `method` (METHODS, or
    `auto`); `decoder`: the checkpoint's semkp.shape.ShapeDecoder, for `shape`; camera
    (B, n): each point's camera id, for the decoder's missing-camera reading (None: none)."""
    method = resolve_method(method, decoder)
    if method == "argmax":
        return argmax_keypoints(heat, points)
    if not radius > 0:
        raise SemkpError(f"keypoint radius = {radius}: expected a positive number of metres")
    if method == "refined":
        return refined_keypoints(heat, points, radius)
    return decoder.keypoints(heat, points, radius, camera)


def keypoint_errors_cm(heat: torch.Tensor, points: torch.Tensor, keypoints: torch.Tensor,
                       method: str = "argmax", radius: float = DEFAULT_RADIUS,
                       decoder=None, camera=None) -> torch.Tensor:
    """The one keypoint error of semkp: heat (B, n, m), points (B, n, 3) m, annotated
    keypoints (B, m, 3) m -> (B, m) float64 centimetres, |extracted - annotated| with the
    keypoints extracted by `method` (camera (B, n) as extract_keypoints). Training's test metrics (semkp.inference.metrics.KeypointError)
    and semkp.inference.evaluate both call it, so they agree on the same checkpoint and scans."""
    kp = extract_keypoints(heat.float(), points.float(), method, radius, decoder, camera)
    return (kp.float() - keypoints.float()).norm(dim=-1).double() * 100.0
