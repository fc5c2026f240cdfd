"""The keypoint shape model: which configurations of the m keypoints form an animal.

A configuration X is an (m, 3) array of keypoints in metres (z up). Its shape is what is
left after removing where the animal stands (translation), which way it faces (rotation
about the vertical axis, yaw) and how big it is (scale): the animal stands upright in
the race, so pitch and roll are kept (the leg tops lie below the hip and neck), while
size is a free factor so an animal larger or smaller than the training herd is not
penalised for its size.

Fit (generalised Procrustes analysis restricted to yaw, translation and scale): every
training configuration and its mirror image (x negated, columns permuted by the
schema's flip permutation, so left and right are modelled alike) is aligned to a mean
shape of unit Frobenius norm; the residuals of the aligned shapes give a Gaussian
(covariance + an isotropic floor `floor**2`, in the mean's unit). The score of a
configuration is the squared Mahalanobis distance d2 of its aligned residual.

Build (`build_sigma`; semkp.shape.fit fits with 0.1): the herd's covariance widened by a
per-axis scale of sd build_sigma (the scale augmentation's diag(sx, sy, sz), each
~ N(1, sigma)), so an animal wider, deeper or longer for its size than the training herd
costs what the augmentation says such animals are, not what the narrower herd says.
Exact to second order by sigma points: every shape and six copies of it, each scaled by
1 +- sqrt(3.5) * build_sigma along one axis (among the 7, each axis then carries
variance build_sigma**2 beyond the herd's).

Occlusion: for every "pattern" (all keypoints, or all but one), the model keeps the
Gaussian of the present keypoints aligned on those alone, and a linear regression of
the missing keypoint's aligned position on that residual, so a keypoint without heat
support can be placed from the others (`place_missing`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semkp.errors import SemkpError

#: Procrustes iterations of the fit: the mean shape moves by < 1e-9 after ~5.
GPA_ITERATIONS = 20
#: Default isotropic floor of the residual's sd, in the mean's unit (~1.7 m for cattle,
#: so 0.01 is ~1.7 cm): annotation noise that a narrow training herd does not show.
DEFAULT_FLOOR = 0.01
#: Re-alignments of `ShapeModel.map_refine` (pre-registered as 3). Each keypoint moves
#: ~2 cm (median, bundled model's validation scans, tau 1e-3), and the 3rd solve is
#: within 0.7 mm of the 10th (validation RMSE 4.121 against 4.122 cm).
MAP_ITERATIONS = 3
#: Sigma-point offset of the build widening: two copies of 7 members at +-k sigma along an
#: axis give that axis variance 2 k^2 sigma^2 / 7 = sigma^2.
BUILD_SIGMA_POINT = float(np.sqrt(3.5))
#: build_sigma is refused from this on: the sigma points' smallest factor 1 - sqrt(3.5) * 0.5
#: (0.065) is still a scale, not a collapse or a mirror.
MAX_BUILD_SIGMA = 0.5
#: Fewest training configurations for a fit (with their mirror images, twice as many
#: shapes; the floor keeps the covariance invertible however few there are).
MIN_CONFIGURATIONS = 3


# ----------------------------------------------------------------------------- alignment
def similarity_align(X: np.ndarray, mean: np.ndarray, w: np.ndarray | None = None):
    """Align configurations to `mean` by yaw, translation and scale (least squares).

    X (..., m, 3) metres, mean (m, 3), w (m,) 0/1 weights (None: all keypoints). Returns
    (aligned (..., m, 3) in the mean's unit, residual (..., m, 3) = aligned - mean centred
    on the weighted keypoints, and the transform (scale (...,), cos (...,), sin (...,),
    centroid (..., 3), mean centroid (3,))) such that
    aligned = scale * Rz(theta) (X - centroid) + mean centroid. Rows with w = 0 are
    aligned too (by the transform of the others), so a missing keypoint's place can be read.
    """
    X = np.asarray(X, dtype=np.float64)
    m = X.shape[-2]
    w = np.ones(m) if w is None else np.asarray(w, dtype=np.float64)
    wn = w / w.sum()
    c = np.einsum("j,...jk->...k", wn, X)                        # (..., 3)
    mc = wn @ mean                                               # (3,)
    Xc = X - c[..., None, :]
    Mc = mean - mc
    ax, ay, az = Xc[..., 0], Xc[..., 1], Xc[..., 2]
    bx, by, bz = Mc[:, 0], Mc[:, 1], Mc[:, 2]
    t_re = (w * (ax * bx + ay * by)).sum(-1)
    t_im = (w * (ax * by - ay * bx)).sum(-1)
    t_abs = np.hypot(t_re, t_im)
    safe = np.where(t_abs > 0, t_abs, 1.0)
    cos = np.where(t_abs > 0, t_re / safe, 1.0)
    sin = np.where(t_abs > 0, t_im / safe, 0.0)
    norm2 = (w * (ax * ax + ay * ay + az * az)).sum(-1)
    scale = (t_abs + (w * az * bz).sum(-1)) / np.where(norm2 > 0, norm2, 1.0)
    scale = np.where(norm2 > 0, scale, 0.0)
    rx = cos[..., None] * ax - sin[..., None] * ay
    ry = sin[..., None] * ax + cos[..., None] * ay
    aligned = scale[..., None, None] * np.stack([rx, ry, az], axis=-1) + mc
    residual = aligned - mean
    return aligned, residual, (scale, cos, sin, c, mc)


def unalign(Y: np.ndarray, transform) -> np.ndarray:
    """Points Y (..., k, 3) in the mean's frame back to metres by the inverse of
    `similarity_align`'s transform."""
    scale, cos, sin, c, mc = transform
    Yc = np.asarray(Y, dtype=np.float64) - mc
    s = np.where(scale > 0, scale, 1.0)[..., None]
    x = (cos[..., None] * Yc[..., 0] + sin[..., None] * Yc[..., 1]) / s
    y = (-sin[..., None] * Yc[..., 0] + cos[..., None] * Yc[..., 1]) / s
    z = Yc[..., 2] / s
    return np.stack([x, y, z], axis=-1) + c[..., None, :]


def mirror(X: np.ndarray, flip_permutation) -> np.ndarray:
    """The mirror image of configurations (..., m, 3): x negated, left and right swapped."""
    Y = np.array(X, dtype=np.float64)[..., list(flip_permutation), :]
    Y[..., 0] *= -1.0
    return Y


# ----------------------------------------------------------------------------- the model
@dataclass
class ShapeModel:
    """A Gaussian over keypoint shapes (see the module docstring).

    mean (m, 3): the mean shape, centred, unit Frobenius norm.
    patterns: for each pattern p (0: all present; 1 + j: keypoint j missing) a dict with
      `present` (m,) bool, `precision` (3k, 3k) of the present rows' residual, `offset`
      the expected d2 of the training shapes under it (their mean), and for p > 0
      `regress` (3, 3k) and `missing_mean` (3,): the missing keypoint's aligned place is
      missing_mean + regress @ residual.
    floor: the isotropic floor of the residual sd (mean's unit); n_fit: configurations.
    """

    mean: np.ndarray
    patterns: list
    flip_permutation: tuple
    floor: float
    n_fit: int
    size_m: float  # median Frobenius norm of the centred training configurations (metres)
    build_sigma: float = 0.0  # sd of the per-axis scale the covariance was widened by (0: the herd's own)

    @property
    def m(self) -> int:
        return int(self.mean.shape[0])

    # -- fitting ---------------------------------------------------------------------
    @classmethod
    def fit(cls, keypoints: np.ndarray, flip_permutation, floor: float = DEFAULT_FLOOR,
            build_sigma: float = 0.0) -> "ShapeModel":
        """keypoints (N, m, 3) metres, one configuration each -> ShapeModel; `build_sigma`
        > 0 widens the herd's covariance by a per-axis scale of that sd (module docstring).

        SemkpError on too few configurations, a wrong shape or non-finite values."""
        K = np.asarray(keypoints, dtype=np.float64)
        if K.ndim != 3 or K.shape[-1] != 3:
            raise SemkpError(f"shape model: keypoints of shape {K.shape}, expected (N, m, 3)")
        if len(K) < MIN_CONFIGURATIONS:
            raise SemkpError(f"shape model: {len(K)} annotated configurations, at least "
                             f"{MIN_CONFIGURATIONS} needed to fit one")
        if not np.isfinite(K).all():
            raise SemkpError("shape model: keypoints hold NaN or infinite values")
        if len(flip_permutation) != K.shape[1]:
            raise SemkpError(f"shape model: flip permutation of {len(flip_permutation)} "
                             f"for {K.shape[1]} keypoints")
        if not floor > 0:
            raise SemkpError(f"shape model: floor = {floor}, expected a positive number")
        build_sigma = check_build_sigma(build_sigma)
        size = float(np.median(np.linalg.norm(K - K.mean(1, keepdims=True), axis=(1, 2))))
        data = np.concatenate([K, mirror(K, flip_permutation)])
        if build_sigma > 0:
            data = np.concatenate([data] + [data * f for f in build_factors(build_sigma)])
        m = K.shape[1]
        mean = _normalised(data[0] - data[0].mean(0))
        for _ in range(GPA_ITERATIONS):
            aligned, _, _ = similarity_align(data, mean)
            new = _normalised(aligned.mean(0) - aligned.mean((0, 1)))
            new, _, _ = similarity_align(new, mean)  # keep the mean's heading fixed
            new = _normalised(new - new.mean(0))
            if np.abs(new - mean).max() < 1e-12:
                mean = new
                break
            mean = new
        patterns = [_pattern(data, mean, np.ones(m, bool), floor)]
        for j in range(m):
            present = np.ones(m, bool)
            present[j] = False
            patterns.append(_pattern(data, mean, present, floor))
        return cls(mean=mean, patterns=patterns, flip_permutation=tuple(int(p) for p in flip_permutation),
                   floor=float(floor), n_fit=int(len(K)), size_m=size, build_sigma=float(build_sigma))

    # -- scoring ---------------------------------------------------------------------
    def d2(self, X: np.ndarray, pattern: int = 0) -> np.ndarray:
        """Squared Mahalanobis distance of configurations X (..., m, 3) metres under
        pattern `pattern` (0: all keypoints; 1 + j: keypoint j ignored) -> (...,)."""
        p = self.patterns[pattern]
        _, r, _ = similarity_align(X, self.mean, p["present"])
        rp = r[..., p["present"], :].reshape(*r.shape[:-2], -1)
        return np.einsum("...i,ij,...j->...", rp, p["precision"], rp)

    def place_missing(self, X: np.ndarray, j: int) -> np.ndarray:
        """Where keypoint j belongs given the others: X (..., m, 3) metres (row j is
        ignored) -> (..., 3) metres, the conditional mean of the fitted Gaussian."""
        p = self.patterns[1 + j]
        _, r, tr = similarity_align(X, self.mean, p["present"])
        rp = r[..., p["present"], :].reshape(*r.shape[:-2], -1)
        y = p["missing_mean"] + rp @ p["regress"].T                     # (..., 3) aligned
        return unalign(y[..., None, :], tr)[..., 0, :]

    def map_refine(self, O: np.ndarray, tau: float, iterations: int = MAP_ITERATIONS,
                   weights: np.ndarray | None = None) -> np.ndarray:
        """The most probable configuration near observed keypoints O (..., m, 3) metres.

        X minimises |X - O|^2 + tau * d2(X): O's keypoints carry an error of variance tau
        (m^2 per coordinate) and the shape model is the prior, so each keypoint moves
        towards where the others and the herd's shape put it, by as much as its own
        error against the herd's spread allows (directions the herd varies in little
        move most). With the alignment (yaw, scale, centroid) held at the current X, the
        residual is linear in X and the minimum is one (3m, 3m) solve; `iterations`
        re-align and solve again. tau = 0 returns O. `weights` (..., m), optional: each
        keypoint's observation term scaled by it (its error variance tau / weight; None:
        all 1), so a keypoint weighted near 0 is left to the others and the shape.
        -> (..., m, 3) metres."""
        O = np.asarray(O, dtype=np.float64)
        if not tau > 0:
            return O.copy()
        m = self.m
        p = self.patterns[0]
        centre = np.eye(m) - 1.0 / m                       # X - centroid = centre @ X
        o = O.reshape(*O.shape[:-2], 3 * m)
        w = np.ones(O.shape[:-1]) if weights is None else np.broadcast_to(np.asarray(weights, np.float64), O.shape[:-1])
        W = np.repeat(w, 3, axis=-1)                       # (..., 3m), row-major like o
        X = O
        for _ in range(int(iterations)):
            _, _, (scale, cos, sin, _, mc) = similarity_align(X, self.mean)
            R = np.zeros(O.shape[:-2] + (3, 3))
            R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = cos, -sin, sin, cos
            R[..., 2, 2] = 1.0
            # residual r = scale * B x - vec(mean - mc), B = centre (x) R (row-major vec)
            B = np.einsum("ij,...kl->...ikjl", centre, R).reshape(*O.shape[:-2], 3 * m, 3 * m)
            sB = scale[..., None, None] * B
            BtP = np.swapaxes(sB, -1, -2) @ p["precision"]
            A = W[..., :, None] * np.eye(3 * m) + tau * BtP @ sB
            b = W * o + tau * (BtP @ (self.mean - mc).reshape(3 * m))
            X = np.linalg.solve(A, b[..., None])[..., 0].reshape(O.shape)
        return X

    # -- storage ---------------------------------------------------------------------
    def to_meta(self) -> dict:
        """Plain lists and numbers (a checkpoint's meta holds no arrays)."""
        pats = []
        for p in self.patterns:
            q = {"present": [bool(v) for v in p["present"]], "precision": p["precision"].tolist(),
                 "offset": float(p["offset"])}
            if "regress" in p:
                q["regress"] = p["regress"].tolist()
                q["missing_mean"] = p["missing_mean"].tolist()
            pats.append(q)
        return {"kind": "yaw_similarity_gaussian", "mean": self.mean.tolist(), "patterns": pats,
                "flip_permutation": list(self.flip_permutation), "floor": self.floor,
                "n_fit": self.n_fit, "size_m": self.size_m, "build_sigma": self.build_sigma}

    @classmethod
    def from_meta(cls, meta: dict) -> "ShapeModel":
        """The inverse of to_meta (SemkpError on anything else)."""
        try:
            if meta.get("kind") != "yaw_similarity_gaussian":
                raise SemkpError(f"shape model of kind {meta.get('kind')!r}: this semkp reads "
                                 "'yaw_similarity_gaussian'")
            pats = []
            for q in meta["patterns"]:
                p = {"present": np.asarray(q["present"], bool),
                     "precision": np.asarray(q["precision"], np.float64), "offset": float(q["offset"])}
                if "regress" in q:
                    p["regress"] = np.asarray(q["regress"], np.float64)
                    p["missing_mean"] = np.asarray(q["missing_mean"], np.float64)
                pats.append(p)
            return cls(mean=np.asarray(meta["mean"], np.float64), patterns=pats,
                       flip_permutation=tuple(meta["flip_permutation"]), floor=float(meta["floor"]),
                       n_fit=int(meta["n_fit"]), size_m=float(meta["size_m"]),
                       build_sigma=float(meta.get("build_sigma", 0.0)))
        except (KeyError, TypeError, ValueError) as e:
            if isinstance(e, SemkpError):
                raise
            raise SemkpError(f"unreadable shape model in the checkpoint meta ({type(e).__name__}: {e})") from None


def check_build_sigma(value) -> float:
    """`build_sigma` as a float (None or "" or "null": 0, none); SemkpError unless in
    [0, MAX_BUILD_SIGMA). The one check: ShapeModel.fit, training and python -m semkp.shape."""
    try:
        v = float(0.0 if value in (None, "", "null") else value)
    except (TypeError, ValueError):
        v = float("nan")
    if not 0.0 <= v < MAX_BUILD_SIGMA:
        raise SemkpError(f"build_sigma = {value!r}: expected a number in [0, {MAX_BUILD_SIGMA:g}) (the sd "
                         "of the per-axis scale the shape model allows beyond the herd; 0: none)")
    return v


def build_factors(sigma: float) -> list[np.ndarray]:
    """The six per-axis scale factors (3,) of the build widening's sigma points:
    1 +- BUILD_SIGMA_POINT * sigma along x, y and z in turn."""
    out = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            f = np.ones(3)
            f[axis] += sign * BUILD_SIGMA_POINT * sigma
            out.append(f)
    return out


def _normalised(X: np.ndarray) -> np.ndarray:
    return X / np.linalg.norm(X)


def _pattern(data: np.ndarray, mean: np.ndarray, present: np.ndarray, floor: float) -> dict:
    """The Gaussian of the present rows of `data` (N, m, 3) aligned on them alone."""
    _, r, _ = similarity_align(data, mean, present.astype(float))
    rp = r[:, present, :].reshape(len(data), -1)
    cov = rp.T @ rp / len(data) + floor ** 2 * np.eye(rp.shape[1])
    precision = np.linalg.inv(cov)
    out = {"present": present, "precision": precision,
           "offset": float(np.einsum("ni,ij,nj->n", rp, precision, rp).mean())}
    if not present.all():
        j = int(np.flatnonzero(~present)[0])
        aligned_missing = (r[:, j, :] + mean[j])                         # (N, 3) aligned frame
        mu = aligned_missing.mean(0)
        # ridge regression (the floor as prior) of the missing row on the present residual
        A = rp.T @ rp + len(data) * floor ** 2 * np.eye(rp.shape[1])
        regress = np.linalg.solve(A, rp.T @ (aligned_missing - mu)).T    # (3, 3k)
        out.update(regress=regress, missing_mean=mu)
    return out
