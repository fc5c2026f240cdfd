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

The parameters, their config and their draw are in `semkp.augment.params`, the
per-transform pieces in `semkp.augment.transforms`; this module holds the targets,
`apply` and `augment`, and re-exports the rest.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

# Re-exported: semkp.augment stays the one import for callers.
from semkp.augment.params import (CLOUD_END, PARTS, AugmentParams, check_config, defaults,
                                  sample_params)
from semkp.augment.transforms import _affine_rows, _linear, camera_affine, camera_rows, target_update
from semkp.errors import SemkpError
from semkp.scan import CATTLE, KeypointSchema, Scan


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
