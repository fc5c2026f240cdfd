"""Test-time augmentation: one scan seen through K views, for `predict tta=K`.

    view 0          the single pass: every point the model is given, as is
    views 1..K-1    a seeded random subset of `fraction` of those points (the issue's
                    18000 of 20000), every second one (views 1, 3, ...) also mirrored in
                    x about the cloud's mean x, with the heat channels relabelled by the
                    schema's flip permutation (`mirror=False` turns that off)

The answer is the averaged heat: each point's heat averaged over the views that saw it
(view 0 sees all), and the keypoints and confidences extracted from it as for one pass.
The second uncertainty is the spread: each view's own keypoints (extracted on its own
points, mapped back to the original frame and labels) scatter around their mean by a
root mean square distance (`semkp.inference.uncertainty.keypoint_spread`).

K = 1 returns the single pass itself (`Predictor.predict`), bit for bit. Each view goes
through `Predictor.predict`, so with the predictor's `mirror` on (the default) every
view's heat is already averaged with its mirror image's (semkp.models.mirror); the
mirrored views here then look at a mirrored subset, which differs from view 0's points.
"""
from __future__ import annotations

import zlib

import numpy as np

from semkp.inference.keypoints import DEFAULT_RADIUS, confidence, peak_index
from semkp.inference.uncertainty import keypoint_spread

#: Share of the points each extra view keeps.
DEFAULT_FRACTION = 0.9


def mirror_x(points: np.ndarray, centre_x: float) -> np.ndarray:
    """points (n, 3) mirrored in x about x = centre_x (right <-> left), float32."""
    out = np.array(points, dtype=np.float32, copy=True)
    out[:, 0] = np.float32(2.0 * centre_x) - out[:, 0]
    return out


def predict_views(predictor, points: np.ndarray, k: int = 1, fraction: float = DEFAULT_FRACTION,
                  mirror: bool = True, seed: int = 0, name: str = "", method: str = "auto",
                  radius: float = DEFAULT_RADIUS, camera: np.ndarray | None = None) -> dict:
    """points (n, 3) -> dict as `Predictor.predict` (heat (n, m), keypoints (m, 3),
    confidence (m,), peak (m,)) plus views (K, m, 3) each view's keypoints, spread (m,)
    metres, k, and single: view 0's own `Predictor.predict` dict (the single pass).
    Views are seeded by (seed, name, view). camera (n,): each point's camera id, for the
    shape decoder's missing-camera reading (None: none; the mirrored views go without it,
    their left and right being swapped against the camera table)."""
    import torch

    k = int(k)
    if k < 1:
        from semkp.errors import SemkpError
        raise SemkpError(f"tta={k}: expected a number of views >= 1")
    first = predictor.predict(points, method, radius, camera)
    if k == 1:
        return {**first, "views": first["keypoints"][None], "spread": np.zeros(len(first["confidence"])),
                "k": 1, "single": first}
    if not 0 < fraction <= 1:
        from semkp.errors import SemkpError
        raise SemkpError(f"tta_fraction={fraction}: expected a share in (0, 1]")
    n = points.shape[0]
    perm = np.asarray(predictor.schema.flip_permutation, np.int64)
    total = first["heat"].astype(np.float64)
    count = np.ones(n)
    views = [first["keypoints"]]
    cx = float(points[:, 0].astype(np.float64).mean())
    keep = max(1, int(round(fraction * n)))
    for v in range(1, k):  # loop over views
        rng = np.random.default_rng([int(seed), zlib.crc32(name.encode()), v])
        rows = np.sort(rng.choice(n, keep, replace=False))
        flip = mirror and v % 2 == 1
        pts = points[rows]
        # a mirrored view's right side is the animal's left: the camera table's keypoints
        # would be the wrong ones, so that view is decoded without the missing-camera reading
        cam = None if camera is None or flip else np.asarray(camera)[rows]
        r = predictor.predict(mirror_x(pts, cx) if flip else pts, method, radius, cam)
        heat, kp = r["heat"], r["keypoints"]
        if flip:  # channel j of the mirrored animal is keypoint perm[j] of this one
            heat, kp = heat[:, perm], mirror_x(kp[perm], cx)
        total[rows] += heat
        count[rows] += 1
        views.append(kp)
    heat = (total / count[:, None]).astype(np.float32)
    h = torch.from_numpy(heat)[None]
    x = torch.from_numpy(np.ascontiguousarray(points, dtype=np.float32))[None]
    views = np.stack(views)
    return {"heat": heat, **predictor.keypoints_of(h, x, method, radius, camera),
            "confidence": confidence(h)[0].numpy(), "peak": peak_index(h)[0].numpy(),
            "views": views, "spread": keypoint_spread(views), "k": k, "single": first}
