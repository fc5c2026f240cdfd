"""The parameters of the paper's augmentations (semkp.augment): their config and their draw.

This module holds what one augmentation is and how it is chosen: the config parts
(PARTS) and the paper defaults (`defaults()`: conf/aug/none.yaml), `AugmentParams` (every value one augmentation
uses, and its matrix T), `check_config` (an aug config validated and merged over the
defaults) and `sample_params` (every random number of one augmentation, drawn in a fixed
order so that ablations stay paired). Applying them is `semkp.augment.apply`.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from semkp.errors import SemkpError
from semkp.scan import CATTLE, KeypointSchema

#: Parts of an augmentation config, in the order their random numbers are drawn.
PARTS = ("calibration", "dropout", "scale", "flip", "shear_sideway", "shear_forward")
#: Parts that are not the paper's: where the cloud ends (semkp.augment.cloud_end). They
#: draw from their own random stream, so switching them on changes no other part's draw.
CLOUD_END = ("strays", "cut")
#: Not the paper's either: a keypoint's main cameras dropped (semkp.augment.occlusion),
#: on a random stream of its own as well.
OCCLUSION = ("occlusion",)
#: Every part of an aug config: the keys of conf/aug/none.yaml.
ALL_PARTS = PARTS + CLOUD_END + OCCLUSION



@functools.lru_cache(maxsize=1)
def _defaults() -> dict[str, dict]:
    import yaml
    from semkp.cli import CONF_DIR
    path = Path(CONF_DIR) / "aug" / "none.yaml"
    data = yaml.safe_load(path.read_text())
    if set(data) != set(ALL_PARTS):
        raise SemkpError(f"expected the parts {list(ALL_PARTS)}", path)
    return data


def defaults() -> dict[str, dict]:
    """The paper's values, every part disabled: conf/aug/none.yaml (the one place they are
    written; a part or key an aug config leaves out takes its value from there)."""
    return {k: dict(v) for k, v in _defaults().items()}

# Guards against draws that would break the geometry, far out in the tails:
# a scale <= 0 would be an unlabelled mirror, a shear angle near pi/2 an infinite h.
_MIN_SCALE = 0.1           # 9 sigma below 1 for sigma 0.1
_MAX_SHEAR_THETA = math.pi / 4  # 5 sigma for sigma pi/20


# ----------------------------------------------------------------------------- matrices (the factors of T)
def scale_matrix(s: Sequence[float]) -> np.ndarray:
    """T_scale = diag(sx, sy, sz)."""
    return np.diag(np.asarray(s, dtype=np.float64).reshape(3))


def flip_matrix(flip: bool) -> np.ndarray:
    """T_flip = diag(f, 1, 1), f = -1 when flipping (mirror x: right <-> left)."""
    return np.diag([-1.0 if flip else 1.0, 1.0, 1.0])


def shear_side_matrix(h: float) -> np.ndarray:
    """T_shear_side: y' = y + h x."""
    return np.array([[1.0, 0.0, 0.0], [h, 1.0, 0.0], [0.0, 0.0, 1.0]])


def shear_forward_matrix(h: float) -> np.ndarray:
    """T_shear_forward: y' = y + h z."""
    return np.array([[1.0, 0.0, 0.0], [0.0, 1.0, h], [0.0, 0.0, 1.0]])


# ----------------------------------------------------------------------------- params
@dataclass
class AugmentParams:
    """Every value one augmentation uses.

    scale          (3,) per-axis factors (sx, sy, sz), 1 = neutral
    flip           mirror x (and permute keypoint columns by `flip_permutation`)
    h_side         shear sideways factor: y' = y + h_side * x   (h = tan(theta))
    h_forward      shear forward factor:  y' = y + h_forward * z
    rotations      camera id -> (3,) rotation vector (axis * angle, rad) about the
                   camera's point centroid; a camera not listed gets no noise
    translations   camera id -> (3,) translation, metres
    dropped        camera ids whose points are removed
    flip_permutation  the schema's column permutation; needed only when `flip`
    """

    scale: np.ndarray = field(default_factory=lambda: np.ones(3))
    flip: bool = False
    h_side: float = 0.0
    h_forward: float = 0.0
    rotations: Mapping[int, np.ndarray] = field(default_factory=dict)
    translations: Mapping[int, np.ndarray] = field(default_factory=dict)
    dropped: tuple[int, ...] = ()
    flip_permutation: tuple[int, ...] | None = None

    @classmethod
    def identity(cls) -> "AugmentParams":
        """Neutral parameters: `apply` then only computes the targets."""
        return cls()

    def matrix(self) -> np.ndarray:
        """T = T_scale T_flip T_shear_side T_shear_forward, (3,3), acting on column vectors."""
        return (scale_matrix(self.scale) @ flip_matrix(self.flip)
                @ shear_side_matrix(self.h_side) @ shear_forward_matrix(self.h_forward))

    def has_calibration(self) -> bool:
        return bool(self.rotations) or bool(self.translations)


# ----------------------------------------------------------------------------- config
def _part(cfg: Mapping | None, name: str) -> dict:
    """One part of an aug config merged over the paper defaults (unknown keys refused)."""
    out = dict(_defaults()[name])
    node = None if cfg is None else cfg.get(name)
    if node is not None:
        unknown = set(node.keys()) - set(out)
        if unknown:
            raise SemkpError(f"aug.{name}: unknown key(s) {sorted(unknown)}; "
                             f"expected {sorted(out)}")
        out.update({k: node[k] for k in node.keys()})
    return out


def check_config(cfg: Mapping | None) -> dict[str, dict]:
    """Validate an aug config (see conf/aug/) and return it as plain dicts with defaults."""
    if cfg is not None:
        unknown = set(cfg.keys()) - set(ALL_PARTS)
        if unknown:
            raise SemkpError(f"aug: unknown part(s) {sorted(unknown)}; expected {list(ALL_PARTS)}")
    parts = {name: _part(cfg, name) for name in ALL_PARTS}
    checks = [("calibration", "rotation_sigma", 0, None), ("calibration", "translation_sigma", 0, None),
              ("dropout", "keep_prob", 0, 1), ("scale", "sigma", 0, None), ("flip", "prob", 0, 1),
              ("shear_sideway", "theta_sigma", 0, None), ("shear_forward", "theta_sigma", 0, None),
              ("strays", "max_share", 0, 0.2), ("cut", "prob", 0, 1),
              ("occlusion", "prob", 0, 1), ("occlusion", "radius", 1e-3, None)]
    for name, key, lo, hi in checks:
        v = parts[name][key]
        if not isinstance(v, (int, float)) or v < lo or (hi is not None and v > hi):
            raise SemkpError(f"aug.{name}.{key} = {v!r}: expected a number in "
                             f"[{lo}, {'inf' if hi is None else hi}]")
    depth = parts["cut"]["depth"]
    if (not isinstance(depth, (list, tuple)) or len(depth) != 2
            or not all(isinstance(d, (int, float)) for d in depth) or not 0 <= depth[0] <= depth[1]):
        raise SemkpError(f"aug.cut.depth = {depth!r}: expected [low, high] metres, 0 <= low <= high")
    cams = parts["occlusion"]["cameras"]
    if (not isinstance(cams, (list, tuple)) or not cams
            or not all(isinstance(k, int) and not isinstance(k, bool) and k >= 1 for k in cams)):
        raise SemkpError(f"aug.occlusion.cameras = {cams!r}: expected a non-empty list of "
                         "camera counts >= 1, e.g. [1, 2]")
    return parts


# ----------------------------------------------------------------------------- sampling
def sample_params(rng: np.random.Generator, cfg: Mapping | None, cameras: Sequence[int],
                  schema: KeypointSchema = CATTLE) -> AugmentParams:
    """Draw one augmentation's parameters.

    rng      a numpy Generator (seed it per sample: see semkp.data)
    cfg      an aug config (conf/aug/*.yaml): per part `enabled` and its parameters
    cameras  the camera ids present in the scan, e.g. np.unique(scan.camera)
    schema   gives the flip permutation

    Every part's random numbers are always drawn, in a fixed order, and disabled parts
    are then set neutral: so for one seed `aug=scale` and `aug=all` share their scale,
    which keeps ablations paired.
    Calibration rotation vectors have i.i.d. N(0, rotation_sigma) components (isotropic;
    for such small angles the same as per-axis Euler noise of that sigma); translations
    i.i.d. N(0, translation_sigma) per axis. Dropout keeps each camera with keep_prob
    and, if that would drop every camera, keeps one chosen uniformly.
    """
    p = check_config(cfg)
    cams = np.unique(np.asarray(cameras, dtype=np.int64).reshape(-1))
    C = cams.size
    rot = rng.normal(0.0, 1.0, (C, 3)) * p["calibration"]["rotation_sigma"]
    trans = rng.normal(0.0, 1.0, (C, 3)) * p["calibration"]["translation_sigma"]
    keep = rng.random(C) < p["dropout"]["keep_prob"]
    rescue = rng.integers(C) if C else 0
    scale = 1.0 + rng.normal(0.0, 1.0, 3) * p["scale"]["sigma"]
    flip = bool(rng.random() < p["flip"]["prob"])
    theta_s = rng.normal(0.0, 1.0) * p["shear_sideway"]["theta_sigma"]
    theta_f = rng.normal(0.0, 1.0) * p["shear_forward"]["theta_sigma"]

    calib = p["calibration"]["enabled"] and C > 0
    if C and not keep.any():
        keep[rescue] = True  # never drop every camera
    ids = cams.tolist()
    return AugmentParams(
        scale=np.maximum(scale, _MIN_SCALE) if p["scale"]["enabled"] else np.ones(3),
        flip=flip and p["flip"]["enabled"],
        h_side=math.tan(float(np.clip(theta_s, -_MAX_SHEAR_THETA, _MAX_SHEAR_THETA)))
        if p["shear_sideway"]["enabled"] else 0.0,
        h_forward=math.tan(float(np.clip(theta_f, -_MAX_SHEAR_THETA, _MAX_SHEAR_THETA)))
        if p["shear_forward"]["enabled"] else 0.0,
        rotations=dict(zip(ids, rot)) if calib else {},
        translations=dict(zip(ids, trans)) if calib else {},
        dropped=tuple(cams[~keep].tolist()) if p["dropout"]["enabled"] else (),
        flip_permutation=tuple(schema.flip_permutation),
    )
