"""Keypoint metrics as torchmetrics objects, so they reduce correctly under DDP.

The predicted keypoint j of a scan is the point with the highest predicted heat in
channel j (paper, Sec. III-B). Errors are Euclidean distances to the annotated
keypoint, in metres internally and reported in centimetres.
"""
from __future__ import annotations

from typing import Sequence

import torch
from torchmetrics import Metric


def argmax_keypoints(heat: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """heat (B, n, m), points (B, n, 3) -> coordinates (B, m, 3) of each channel's argmax."""
    idx = heat.argmax(dim=1)                                          # (B, m)
    return torch.gather(points, 1, idx.unsqueeze(-1).expand(-1, -1, 3))


class KeypointError(Metric):
    """Argmax keypoint RMSE (cm), per-keypoint RMSE (cm) and PCK at given radii (cm).

    RMSE = sqrt(mean over scans and keypoints of |k_pred - k_true|^2).
    PCK@r = share of (scan, keypoint) pairs with error <= r.
    """

    full_state_update = False
    higher_is_better = False

    def __init__(self, m: int, pck_cm: Sequence[float] = (5.0, 10.0), **kw):
        super().__init__(**kw)
        self.m, self.pck_cm = m, tuple(float(r) for r in pck_cm)
        self.add_state("sq_sum", torch.zeros(m, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("hits", torch.zeros(len(self.pck_cm), dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")

    def update(self, heat: torch.Tensor, points: torch.Tensor, keypoints: torch.Tensor) -> None:
        """heat (B,n,m), points (B,n,3) metres, keypoints (B,m,3) metres."""
        err = (argmax_keypoints(heat, points) - keypoints).norm(dim=-1).double() * 100.0  # (B,m) cm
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
