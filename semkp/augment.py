"""The paper's augmentations for multi-depth-camera scans, and the target update.

Falque et al., ICRA 2023, Sec. III-D. Drawing and applying are separate so that a test
(or a study) can fix every value:

    params = sample_params(rng, cfg, cameras, schema)      # every random number
    scan2, targets = apply(scan, params, target_cfg)        # deterministic

`apply` runs, in this order:
  1. calibration noise: each camera's points are rotated (rotation vector r_c) about
     that camera's point centroid and translated by t_c. It models the rig's
     extrinsic-calibration error, so it moves points but does NOT change their
     geodesic labels (the animal's surface did not change).
  2. T = T_scale T_flip T_shear_side T_shear_forward on points, keypoints (and normals),
     applied about the centroid of the noised cloud so that the animal stays where it
     was (a flip about x = 0 would move it ~1.7 m; distances, hence targets, do not
     depend on the pivot).
  3. target update: Dg* = Dg + |T p_i - T k_j| - |p_i - k_j|, Euclidean distances on
     the calibration-noised cloud, clipped at 0 (skipped when T is orthogonal, i.e. a
     flip alone, which keeps every distance).
  4. RBF (`semkp.geodesic.rbf`, the configured form).
  5. flip permutation of the keypoint columns (targets, keypoints, keypoint_index).
  6. camera dropout: rows of dropped cameras go (`Scan.select`).

What k_j is: the keypoint's VERTEX (point `keypoint_index[j]`) after calibration noise,
not the annotated coordinate. Dg was computed by the heat method from that vertex, so
the update then treats Dg as "Euclidean part + a surface excess" measured from the same
source; it keeps Dg*[kpi[j], j] = 0 exactly (the target stays 1 at the keypoint), and
a vertex moves with its own camera's noise, so p_i and k_j of one camera move rigidly
together. A keypoint with index -1 (its point not in the cloud) falls back to its stored
coordinate, which has no camera and gets no calibration noise. The `keypoints` field
returned is the stored coordinate moved like its vertex (its vertex's camera noise,
then T), so annotated coordinates stay annotated coordinates.

Everything is vectorised: per-camera rotations are one batched Rodrigues and a gather
by camera row; there is no Python loop over points, keypoints or cameras.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from semkp.errors import SemkpError
from semkp.scan import CATTLE, KeypointSchema, Scan

#: Parts of an augmentation config, in the order their random numbers are drawn.
PARTS = ("calibration", "dropout", "scale", "flip", "shear_sideway", "shear_forward")

#: Paper defaults (conf/aug/none.yaml holds the same values, all disabled).
DEFAULTS: dict[str, dict] = {
    "calibration": {"enabled": False, "rotation_sigma": 0.03, "translation_sigma": 0.02},
    "dropout": {"enabled": False, "keep_prob": 0.95},
    "scale": {"enabled": False, "sigma": 0.1},
    "flip": {"enabled": False, "prob": 0.5},
    "shear_sideway": {"enabled": False, "theta_sigma": math.pi / 20},
    "shear_forward": {"enabled": False, "theta_sigma": math.pi / 20},
}

# Guards against draws that would break the geometry, far out in the tails:
# a scale <= 0 would be an unlabelled mirror, a shear angle near pi/2 an infinite h.
_MIN_SCALE = 0.1           # 9 sigma below 1 for sigma 0.1
_MAX_SHEAR_THETA = math.pi / 4  # 5 sigma for sigma pi/20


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


def rodrigues(rotvecs: np.ndarray) -> np.ndarray:
    """Rotation matrices (C,3,3) from rotation vectors (C,3) (axis * angle, rad), batched:
    R = I + sin(a) K + (1 - cos(a)) K^2 with K the cross-product matrix of the unit axis."""
    r = np.asarray(rotvecs, dtype=np.float64).reshape(-1, 3)
    angle = np.linalg.norm(r, axis=1)
    axis = r / np.where(angle > 0, angle, 1.0)[:, None]  # angle 0: K = 0, R = I
    x, y, z = axis.T
    zero = np.zeros_like(x)
    K = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=1).reshape(-1, 3, 3)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


# ----------------------------------------------------------------------------- config
def _part(cfg: Mapping | None, name: str) -> dict:
    """One part of an aug config merged over the paper defaults (unknown keys refused)."""
    out = dict(DEFAULTS[name])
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
        unknown = set(cfg.keys()) - set(PARTS)
        if unknown:
            raise SemkpError(f"aug: unknown part(s) {sorted(unknown)}; expected {list(PARTS)}")
    parts = {name: _part(cfg, name) for name in PARTS}
    checks = [("calibration", "rotation_sigma", 0, None), ("calibration", "translation_sigma", 0, None),
              ("dropout", "keep_prob", 0, 1), ("scale", "sigma", 0, None), ("flip", "prob", 0, 1),
              ("shear_sideway", "theta_sigma", 0, None), ("shear_forward", "theta_sigma", 0, None)]
    for name, key, lo, hi in checks:
        v = parts[name][key]
        if not isinstance(v, (int, float)) or v < lo or (hi is not None and v > hi):
            raise SemkpError(f"aug.{name}.{key} = {v!r}: expected a number in "
                             f"[{lo}, {'inf' if hi is None else hi}]")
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


# ----------------------------------------------------------------------------- applying
# Speed notes (apply must take <= 5 ms on a 20000-point scan, one core):
# - Per-keypoint arrays are (m, n) keypoint-major: numpy's inner loops then run over the
#   n points; (n, 6)-shaped broadcasts and reductions spend their time in 6-long loops.
#   `a.T` of such an array is the (n, m) view handed to rbf and to the Scan.
# - Fresh n*m-sized temporaries cost page faults when malloc has returned the previous
#   sample's memory to the OS (measured: ~600 faults, half the run time on the dev VM).
#   Hence float32, out= buffers, few temporaries, and semkp.memory.keep_freed_memory()
#   in the loader workers.


def target_config(target_cfg: Mapping | None) -> tuple[str, float]:
    """(form, eps) from a target config (conf/target/*.yaml); default reference, 10."""
    target_cfg = target_cfg or {}
    return str(target_cfg.get("form", "reference")), float(target_cfg.get("eps", 10.0))


def compute_targets(scan: Scan, target_cfg: Mapping | None = None) -> np.ndarray:
    """The no-augmentation path: RBF of the scan's geodesic, (n,m) float32."""
    if scan.geodesic is None:
        raise SemkpError(f"scan '{scan.name}': no geodesic distances to make targets from")
    from semkp.geodesic import rbf
    form, eps = target_config(target_cfg)
    dt = _float32_distances(scan)  # (m, n), see speed notes
    return np.ascontiguousarray(rbf(dt.T, form=form, eps=eps), dtype=np.float32)


def _float32_distances(scan: Scan) -> np.ndarray:
    """scan.geodesic as (m, n) float32, refused (SemkpError) when not finite there: NaN,
    inf or beyond float32's range would give NaN targets."""
    with np.errstate(over="ignore"):
        d = np.ascontiguousarray(scan.geodesic.T, dtype=np.float32)
    if not np.isfinite(d).all():
        raise SemkpError(f"scan '{scan.name}': geodesic distances contain NaN, inf or values "
                         "beyond float32; rerun preprocess with overwrite=true")
    return d


def camera_affine(points: np.ndarray, camera: np.ndarray, params: AugmentParams
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-point calibration noise as an affine map p -> A[row] p + b[row].

    points (n,3) metres, camera (n,) ids. Returns A (C+1,3,3), b (C+1,3) float64 and
    row (n,) index into them; row C is the identity, for cameras without parameters.
    Each camera's rotation is about the centroid c of its points:
    p' = R (p - c) + c + t = R p + (c - R c + t).
    """
    rk = np.fromiter(params.rotations.keys(), np.int64, len(params.rotations))
    tk = np.fromiter(params.translations.keys(), np.int64, len(params.translations))
    ids = np.union1d(rk, tk)
    C = ids.size
    rv = np.zeros((C, 3))
    tr = np.zeros((C, 3))
    if rk.size:
        rv[np.searchsorted(ids, rk)] = np.stack(list(params.rotations.values()))
    if tk.size:
        tr[np.searchsorted(ids, tk)] = np.stack(list(params.translations.values()))
    row = camera_rows(ids, camera)
    counts = np.bincount(row, minlength=C + 1)[:C]
    # per axis: bincount wants 1-d weights, and (n,3)-shaped reductions are slow
    sums = np.stack([np.bincount(row, weights=points[:, a], minlength=C + 1)[:C]
                     for a in range(3)], axis=1)
    cent = sums / np.maximum(counts, 1)[:, None]
    R = rodrigues(rv)
    A = np.concatenate([R, np.eye(3)[None]], axis=0)
    b = np.concatenate([cent - np.einsum("cij,cj->ci", R, cent) + tr, np.zeros((1, 3))], axis=0)
    return A, b, row


def camera_rows(ids: np.ndarray, camera: np.ndarray) -> np.ndarray:
    """Row of each point's camera in the sorted id list `ids` (C,), (n,) int64; C where
    the camera is not listed. A lookup table when ids are small (they are camera
    numbers), else a binary search (10x slower)."""
    C = ids.size
    if C == 0:
        return np.zeros(camera.shape[0], np.int64)
    lo, hi = int(min(ids[0], camera.min(initial=0))), int(max(ids[-1], camera.max(initial=0)))
    if lo >= 0 and hi < 1 << 16:
        lut = np.full(hi + 1, C, np.int64)
        lut[ids] = np.arange(C)
        return np.take(lut, camera)
    row = np.minimum(np.searchsorted(ids, camera), C - 1)
    return np.where(ids[row] == camera, row, C)


def _affine_rows(Ar: np.ndarray, br: np.ndarray | None, x: np.ndarray) -> np.ndarray:
    """Row-wise affine map: x (n,3) -> Ar x + br with Ar (n,9) (row-major 3x3 per row)
    and br (n,3) or None; (n,3) float32. Per output coordinate on (n,) columns: numpy's
    batched 3x3 einsum/matmul is several times slower here."""
    x = np.asarray(x, dtype=np.float32)
    out = np.empty((x.shape[0], 3), np.float32)
    for i in range(3):  # the 3 output coordinates
        c = Ar[:, 3 * i] * x[:, 0]
        c += Ar[:, 3 * i + 1] * x[:, 1]
        c += Ar[:, 3 * i + 2] * x[:, 2]
        if br is not None:
            c += br[:, i]
        out[:, i] = c
    return out


def _linear(M: np.ndarray, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """x (n,3) -> x M^T + t for one 3x3 M, (n,3) float32 (see _affine_rows)."""
    x = np.asarray(x, dtype=np.float32)
    out = np.empty((x.shape[0], 3), np.float32)
    for i in range(3):  # the 3 output coordinates
        out[:, i] = (np.float32(t[i]) + np.float32(M[i, 0]) * x[:, 0]
                     + np.float32(M[i, 1]) * x[:, 1] + np.float32(M[i, 2]) * x[:, 2])
    return out


def target_update(points: np.ndarray, sources: np.ndarray, T: np.ndarray,
                  out: np.ndarray | None = None) -> np.ndarray:
    """|T p_i - T k_j| - |p_i - k_j| for points p (n,3) and sources k (m,3), metres.

    Returns (m,n) float32, keypoint-major (see the speed notes); with `out` (m,n) given,
    the update is ADDED to it in place (Dg -> Dg*) and `out` is returned. Rows of T with
    several entries are formed from the per-axis differences first; then the differences
    are squared in place, and a row of T with a single entry (the paper's T has two,
    sx f and sz) reuses that axis's square.
    """
    p = np.asarray(points, dtype=np.float32)
    k = np.asarray(sources, dtype=np.float32)
    m, n = k.shape[0], p.shape[0]
    T = np.asarray(T, dtype=np.float64)
    nz = [np.flatnonzero(T[i]) for i in range(3)]
    D = np.empty((3, m, n), np.float32)  # per-axis differences p_i - k_j
    for a in range(3):  # the 3 axes
        np.subtract(p[:, a][None, :], k[:, a][:, None], out=D[a])
    d1sq = np.zeros((m, n), np.float32)  # |T (p_i - k_j)|^2
    tmp = np.empty((m, n), np.float32)
    for i in range(3):  # rows of T that mix axes, while D still holds differences
        if nz[i].size > 1:
            np.multiply(D[nz[i][0]], np.float32(T[i, nz[i][0]]), out=tmp)
            for a in nz[i][1:]:
                tmp += np.float32(T[i, a]) * D[a]
            np.square(tmp, out=tmp)
            d1sq += tmp
    np.square(D, out=D)
    d0 = np.add(D[0], D[1], out=tmp)
    d0 += D[2]
    np.sqrt(d0, out=d0)  # |p_i - k_j|
    for i in range(3):  # rows of T with a single entry
        if nz[i].size == 1:
            a = nz[i][0]
            np.multiply(D[a], np.float32(T[i, a] ** 2), out=D[a])
            d1sq += D[a]
    np.sqrt(d1sq, out=d1sq)
    d1sq -= d0
    if out is None:
        return d1sq
    out += d1sq
    return out


def apply(scan: Scan, params: AugmentParams | None, target_cfg: Mapping | None = None,
          extras: bool = True) -> tuple[Scan, np.ndarray]:
    """Apply `params` to `scan`; returns (augmented Scan, targets (n',m) float32).

    scan must carry its geodesic (n,m) metres. `params=None` or neutral parameters move
    nothing (the no-aug path: targets only, the caller's arrays).
    With `extras` the returned scan also carries the updated, permuted, row-selected
    Dg* as `geodesic` (so targets equal rbf(scan2.geodesic), except that the reference
    form's column maximum was taken before dropout), normals moved with the points
    (calibration rotation, then T^-T, renormalised) and curvature (unchanged: the
    surface did not change, and the deformations are mild). Without it (the training
    loader: batches hold only points, camera, keypoints and targets) those three are
    None, which saves a third of the time.
    """
    if scan.geodesic is None:
        raise SemkpError(f"scan '{scan.name}': no geodesic distances to make targets from")
    if scan.n == 0:
        raise SemkpError(f"scan '{scan.name}': no points to augment")
    if params is None:
        params = AugmentParams.identity()
    m = scan.m
    T = params.matrix()
    geometric = not np.array_equal(T, np.eye(3))
    # an orthogonal T (a flip alone) keeps every distance: Dg* = Dg exactly, no update
    deforms = geometric and not np.allclose(T.T @ T, np.eye(3), rtol=0, atol=1e-12)
    calib = params.has_calibration()
    if params.flip:
        perm = params.flip_permutation
        if perm is None or len(perm) != m:
            raise SemkpError(f"scan '{scan.name}': flip needs a flip permutation of {m} "
                             f"keypoints, got {perm}")
        perm = np.asarray(perm, dtype=np.int64)

    points, keypoints = scan.points, scan.keypoints
    normals = scan.normals if extras else None
    kpi = scan.keypoint_index
    has_vertex = kpi >= 0
    kv = np.where(has_vertex, kpi, 0)
    # Dg, (m, n) float32 (see the speed notes)
    dg = _float32_distances(scan)

    # 1. calibration noise (float32: the cloud is float32 and mm noise dwarfs rounding)
    if calib:
        A, b, row = camera_affine(points, scan.camera, params)
        A9, b = A.reshape(-1, 9).astype(np.float32), b.astype(np.float32)
        # np.take: 4x faster than fancy indexing for these row gathers
        Ar = np.take(A9, row, axis=0)  # (n, 9): each point's camera rotation
        q = _affine_rows(Ar, np.take(b, row, axis=0), points)
        krow = np.where(has_vertex, row[kv], A.shape[0] - 1)  # a keypoint moves with its vertex
        kq = _affine_rows(A9[krow], b[krow], keypoints)
        if normals is not None:
            normals = _affine_rows(Ar, None, normals)
    else:
        q, kq = points, keypoints

    # 2.-3. geometric transform about the noised cloud's centroid, and the target update
    if geometric:
        if deforms:
            src = np.where(has_vertex[:, None], q[kv], kq)  # k_j: the keypoint's noised vertex
            target_update(q, src, T, out=dg)  # Dg -> Dg* in place
            # Dg >= |p - k| for a true geodesic, so Dg* >= 0; the heat method's small
            # errors can break that near the source, hence the clip.
            np.maximum(dg, 0.0, out=dg)
        g = np.array([q[:, a].mean(dtype=np.float64) for a in range(3)])  # per axis: faster
        shift = g - T @ g  # T (p - g) + g = T p + (g - T g)
        q = _linear(T, shift, q)
        kq = _linear(T, shift, kq)
        if normals is not None:
            # normals transform with the inverse transpose: n' ~ T^-T n
            normals = _linear(np.linalg.inv(T).T, np.zeros(3), normals)
    if normals is not None and (calib or geometric):
        norm = np.sqrt(normals[:, 0] ** 2 + normals[:, 1] ** 2 + normals[:, 2] ** 2)
        normals /= np.maximum(norm, 1e-12)[:, None]

    # 4. RBF (on the (n, m) view: rbf's per-column maximum then runs along memory)
    from semkp.geodesic import rbf
    form, eps = target_config(target_cfg)
    targets = rbf(dg.T, form=form, eps=eps).T.astype(np.float32, copy=False)  # (m, n)

    # 5. flip relabel: new keypoint j is old keypoint perm[j] (mirrored left <-> right)
    if params.flip:
        targets, dg, kq, kpi = targets[perm], dg[perm], kq[perm], kpi[perm]

    # 6. camera dropout
    keep = None
    if params.dropped:
        dropped = np.unique(np.asarray(params.dropped, dtype=np.int64))
        keep = np.flatnonzero(camera_rows(dropped, scan.camera) == dropped.size)
        targets, dg = targets[:, keep], dg[:, keep]
    moved = calib or geometric or params.flip
    out = scan.replace(points=q if moved else points, keypoints=kq, keypoint_index=kpi,
                       geodesic=None, normals=normals if moved else scan.normals,
                       curvature=scan.curvature if extras else None)
    if not extras:
        out.normals = None
    if keep is not None:
        out = out.select(keep)
    if extras:
        if deforms:
            g64 = dg.T.astype(np.float64)
        else:  # Dg unchanged: the caller's float64 values, not their float32 copy
            g64 = scan.geodesic[:, perm] if params.flip else scan.geodesic
            g64 = g64 if keep is None else g64[keep]
        out.geodesic = g64
        out.validate()
    return out, np.ascontiguousarray(targets.T)


def augment(scan: Scan, rng: np.random.Generator, cfg: Mapping | None,
            target_cfg: Mapping | None = None, schema: KeypointSchema = CATTLE,
            extras: bool = False) -> tuple[Scan, np.ndarray]:
    """sample_params + apply, for the data pipeline (no extras by default)."""
    params = sample_params(rng, cfg, np.unique(scan.camera), schema)
    return apply(scan, params, target_cfg, extras=extras)
