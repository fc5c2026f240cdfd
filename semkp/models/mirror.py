"""Mirror test-time augmentation: the heat of a scan as the average of two looks at it.

The animal is left-right symmetric and every training run of `aug=all` mirrors its
scans, so the network answers for the scan and for the scan mirrored in x (about the
cloud's mean x; the heat channels relabelled by the schema's flip permutation) are two
answers to one question. A single pass is far noisier than its accuracy on average
suggests: which points the network's sampling picks moves each keypoint by centimetres
(two 8192-point subsets of one scan disagree by about as much as either is off), and
averaging the two looks' heats removes much of that. On the transfer benchmark drawn
around generator v5 it took PointNet++ (make train, seed 42) from 5.46 to 4.60 cm in
distribution and 5.60 to 4.78 cm over the 20 out-of-distribution collections, KPConv from
4.94 to 4.46 and 4.82 to 4.32 (experiments/RESULTS.md, "Mirror test-time augmentation").

`network_heat` is the one place a heat is computed for keypoints: Predictor (predict,
evaluate, transfer, robustness, annotate), training's test metrics and the shape
decoder's fit on validation scans all come through it. Training's own steps and its
validation (which picks the checkpoint) use the single pass.
"""
from __future__ import annotations

from typing import Sequence

import torch


def mirror_points(points: torch.Tensor) -> torch.Tensor:
    """points (B, n, 3) -> each cloud mirrored in x about its own mean x (right <-> left),
    same dtype and device; y and z unchanged."""
    out = points.clone()
    out[..., 0] = 2.0 * points[..., 0].mean(dim=-1, keepdim=True) - points[..., 0]
    return out


def network_heat(net: torch.nn.Module, points: torch.Tensor, nbrs: dict | None = None,
                 flip_permutation: Sequence[int] | None = None, mirror: bool = True) -> torch.Tensor:
    """The network's heat (B, n, m) for points (B, n, 3): with `mirror` (and a flip
    permutation) the mean of the single pass and of the mirrored scan's pass, whose
    channel perm[j] is keypoint j of this scan. `nbrs` (KPConv's precomputed
    neighbourhoods) serve the single pass only: the mirrored pass computes its own."""
    heat = net(points, nbrs)
    if not mirror or flip_permutation is None:
        return heat
    perm = torch.as_tensor(list(flip_permutation), dtype=torch.long, device=heat.device)
    mirrored = net(mirror_points(points), None)
    return 0.5 * (heat + mirrored.index_select(-1, perm))
