"""Keypoint metrics as torchmetrics objects, so they reduce correctly under DDP.

The predicted keypoint j of a scan is extracted from channel j of the heat by a method
of semkp.inference.keypoints: `argmax` (the paper, Sec. III-B: the point of highest heat) or
`refined`. Errors are semkp.inference.keypoints.keypoint_errors_cm: Euclidean distances to the
annotated keypoint, in centimetres, the same numbers semkp.inference.evaluate reports.
"""
from __future__ import annotations

from typing import Sequence

import torch
from torchmetrics import Metric

from semkp.inference.keypoints import DEFAULT_RADIUS, argmax_keypoints, keypoint_errors_cm  # noqa: F401 (argmax_keypoints: re-exported)


class KeypointError(Metric):
    """Keypoint RMSE (cm), per-keypoint RMSE (cm) and PCK at given radii (cm), of the
    keypoints a method extracts (argmax by default, the paper's; `shape` needs
    `.decoder`).

    RMSE = sqrt(mean over scans and keypoints of |k_pred - k_true|^2).
    PCK@r = share of (scan, keypoint) pairs with error <= r.
    """

    full_state_update = False
    higher_is_better = False

    def __init__(self, m: int, pck_cm: Sequence[float] = (5.0, 10.0), method: str = "argmax",
                 radius: float = DEFAULT_RADIUS, **kw):
        super().__init__(**kw)
        self.m, self.pck_cm = m, tuple(float(r) for r in pck_cm)
        self.method, self.radius = method, float(radius)
        # method "shape": the semkp.shape.ShapeDecoder, set once it is fitted (training
        # fits it at the end of fit, on the training split; semkp.module.on_test_start)
        self.decoder = None
        self.add_state("sq_sum", torch.zeros(m, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("hits", torch.zeros(len(self.pck_cm), dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")

    def update(self, heat: torch.Tensor, points: torch.Tensor, keypoints: torch.Tensor,
               camera: torch.Tensor | None = None) -> None:
        """heat (B,n,m), points (B,n,3) metres, keypoints (B,m,3) metres; camera (B,n) each
        point's camera id (the shape decoder reads missing cameras from it; None: not)."""
        err = keypoint_errors_cm(heat, points, keypoints, self.method, self.radius, self.decoder,
                                 camera)  # (B, m) cm
        self.sq_sum += err.square().sum(0)
        self.count += err.shape[0]
        radii = torch.tensor(self.pck_cm, dtype=err.dtype, device=err.device)
        self.hits += (err.unsqueeze(-1) <= radii).sum(dim=(0, 1))

    def compute(self) -> dict[str, torch.Tensor]:
        count = self.count.clamp(min=1)
        per_kp = (self.sq_sum / count).sqrt()
        out = {"kp_rmse": (self.sq_sum.sum() / (count * self.m)).sqrt()}
        out.update({f"pck{r:g}": h / (count * self.m) for r, h in zip(self.pck_cm, self.hits)})
        out.update({f"kp_rmse_{j}": per_kp[j] for j in range(self.m)})
        return {k: v.float() for k, v in out.items()}
