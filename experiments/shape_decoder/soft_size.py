"""A shape model whose size is not free: `SoftSize(model, training keypoints, sigma)`.

    python experiments/shape_decoder/soft_size.py CANDIDATES.pkl [sigmas=0.05,0.1,0.2,1]

(CANDIDATES.pkl: headroom.py's cache= of the bundled model) prints the median d2 of the
in-distribution collection's true configurations, of the same with the leg tops stretched
+-12 cm along the race, and of the same 20 % larger, under each sigma.

The default model (semkp.shape.model) removes each configuration's size by a least
squares scale, which also absorbs much of a leg base stretched against the hip and neck
(the real scan's failure: d2 7.6 -> 10.8 for +-12 cm on the test collection's truth). Here
configurations are aligned by yaw and translation only and divided by the herd's
median size, so a larger animal's residual lies along the mean shape; the Gaussian is the
training residuals' covariance (the herd's own size spread included) + the floor + sigma^2
along the mean shape (sigma: a relative size sd allowed beyond the herd's). A placed
keypoint is placed by the default model.
"""
from __future__ import annotations

import numpy as np

from semkp.shape.model import mirror, similarity_align


class SoftSize:
    def __init__(self, model, keypoints: np.ndarray, sigma: float):
        self.model, self.m, self.sigma = model, model.m, float(sigma)
        K = np.asarray(keypoints, np.float64)
        data = np.concatenate([K, mirror(K, model.flip_permutation)])
        r = self.residual(data)
        mvec = model.mean.reshape(-1)
        cov = r.T @ r / len(r) + model.floor ** 2 * np.eye(r.shape[1]) + self.sigma ** 2 * np.outer(mvec, mvec)
        self.precision = np.linalg.inv(cov)

    def residual(self, X: np.ndarray) -> np.ndarray:
        """(..., m, 3) metres -> (..., 3m): aligned by yaw and translation, over the herd's size."""
        _, _, (_, cos, sin, c, mc) = similarity_align(X, self.model.mean)
        Xc = np.asarray(X, np.float64) - c[..., None, :]
        rx = cos[..., None] * Xc[..., 0] - sin[..., None] * Xc[..., 1]
        ry = sin[..., None] * Xc[..., 0] + cos[..., None] * Xc[..., 1]
        aligned = np.stack([rx, ry, Xc[..., 2]], -1) / self.model.size_m + mc
        return (aligned - self.model.mean).reshape(*aligned.shape[:-2], -1)

    def d2(self, X: np.ndarray, pattern: int = 0) -> np.ndarray:
        r = self.residual(X)
        return np.einsum("...i,ij,...j->...", r, self.precision, r)

    def place_missing(self, X: np.ndarray, j: int) -> np.ndarray:
        return self.model.place_missing(X, j)


def training_keypoints(ckpt: str = "pretrained") -> np.ndarray:
    """The training split's annotations (N, m, 3) of today's default data, as training's
    shape model is fitted on them."""
    from hydra import compose, initialize_config_dir
    from pathlib import Path
    from semkp.data import datamodule_for_checkpoint
    from semkp.inference import load_model
    from semkp.shape.fit import configurations_of
    conf = Path(__file__).resolve().parents[2] / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base=None):
        cfg = compose("shape")
    dm = datamodule_for_checkpoint(cfg.data, load_model(ckpt).meta)
    return configurations_of(dm.files["train"])


def main(argv) -> int:
    import pickle
    from stretch_discrimination import stretch
    opts = dict(a.split("=", 1) for a in argv[1:])
    d = pickle.loads(open(argv[0], "rb").read())
    T = np.stack([t for _, t in d["scans"]["in_distribution"]])
    K = training_keypoints()
    stretched = stretch(T, 0.12)
    c = T.mean(1, keepdims=True)
    larger = (T - c) * 1.2 + c
    print(f"the default model: truth {np.median(d['model'].d2(T)):.1f}, stretched "
          f"{np.median(d['model'].d2(stretched)):.1f}, 20 % larger {np.median(d['model'].d2(larger)):.1f}")
    for sig in [float(x) for x in opts.get("sigmas", "0.05,0.1,0.2,1").split(",")]:
        M = SoftSize(d["model"], K, sig)
        print(f"sigma {sig:g}: truth {np.median(M.d2(T)):.1f}, stretched {np.median(M.d2(stretched)):.1f}, "
              f"20 % larger {np.median(M.d2(larger)):.1f}")
    return 0


if __name__ == "__main__":
    import sys
    sys.exit(main(sys.argv[1:]))
