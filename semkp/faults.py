"""Test-time faults of a multi-camera rig, applied to one scan with the augmentation code.

The paper trains with per-camera calibration noise and camera dropout because a rig in
the field has two faults: a camera that moves after calibration (the rig is rebuilt per
collection, and animals kick it) and a frame that does not arrive. This module makes
those faults, at fixed seeded severities, on clean scans, so `semkp.robustness` can
measure what they do to a trained model.

A fault changes the INPUT POINTS only. The keypoints of the returned scans are the
clean scan's annotated coordinates, which is what errors are scored against (a keypoint
whose vertex was dropped or moved keeps its annotated place).

Faults and their exact definitions (severities from conf/fault/default.yaml):
  drop_random    k cameras of the scan, the first k of a uniform random permutation
                 of its camera ids (so the sets of k = 1, 2, 4 are nested), dropped
                 (`Scan.select` of the other cameras' rows, as augment's dropout).
  drop_keypoint  for each keypoint j in turn, the k cameras holding the most points
                 within `radius` (10 cm) of its annotated coordinate are dropped (ties:
                 the lower camera id); j is the affected keypoint, the others controls.
  kick           one camera of the scan (uniform) rotated by theta about its points'
                 centroid, about a uniform random axis, and shifted by t along a uniform
                 random direction: p -> R (p - c) + c + t, through
                 `semkp.augment.camera_affine` (the calibration noise of training).
  row            a whole row of one side dropped (the layout's right_lower, right_upper,
                 left_lower, left_upper, conf/cameras/). Cameras of the row that the scan
                 does not have are noted; a scan with none of them is skipped.
  recalibrated   every camera moved by its own rigid motion, as if calibrated for
                 another collection: rotation vector components ~ N(0, rotation_sigma),
                 translation components ~ N(0, translation_sigma), through camera_affine.
                 The defaults (RECALIBRATION_SIGMAS) give a registration error between
                 cameras with a 95th percentile of about 7 mm (see `registration_error`);
                 `residual=PATH` applies a measured per-camera residual instead.
  strays         round(fraction * n) points added below and beside the body
                 (`add_strays`): trails of flying pixels and a far-side glimpse.
  cut            every point lower than (mean leg-top height - depth) removed, except
                 the keypoint vertices (`cut_below`); the leg tops are affected.

Affected keypoints: for camera faults (drop_random, kick, row) the keypoints for which
the faulted cameras held at least `share` (a quarter) of the clean scan's points within
`radius` (10 cm); drop_keypoint: the occluded keypoint; recalibrated: every keypoint;
strays and cut: the leg tops (keypoint names containing "leg").

Draws are seeded by (seed, fault, scan name) (`fault_rng`): the severities of a fault
share them, so its curve against severity is paired.

Everything per point is vectorised; the loops are over faults, severities and cameras.
"""
from __future__ import annotations

import json
import math
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from semkp.augment import AugmentParams, camera_affine, camera_rows
from semkp.errors import SemkpError
from semkp.scan import CATTLE, KeypointSchema, Scan

#: The faults, in table order (their position also seeds their random draws).
FAULTS = ("drop_random", "drop_keypoint", "kick", "row", "recalibrated", "strays", "cut")

#: Affected keypoints of a camera fault: the faulted cameras held at least SHARE of the
#: clean points within RADIUS (m) of the keypoint.
AFFECTED_RADIUS = 0.10
AFFECTED_SHARE = 0.25

#: Per-camera residual of `recalibrated`: rotation vector sigma (rad) and translation
#: sigma (m) per axis. Derived on the tiny synthetic scans (17 cameras, 2048 points): with
#: translation alone the error between two cameras at a shared point is |t_a - t_b|, a
#: Maxwell variable of scale sqrt(2) sigma_t whose p95 is 3.95 sigma_t (7 mm alone:
#: sigma_t = 1.77 mm; measured 6.9 mm); the rotation adds omega x (p - c), with lever arms
#: |p - c| to the camera's point centroid of 0.21-0.47 m (quartiles, median 0.32 m).
#: Half the variance from each at a 0.3 m lever arm gives sigma_t = 1.25 mm and
#: sigma_r = 1.25 mm / 0.3 m = 0.0042 rad (0.24 deg). Measured with `registration_error`
#: on the 4 tiny test scans, 20 draws each (29340 overlap points): p95 7.0 mm, median 3.6 mm.
RECALIBRATION_SIGMAS = {"rotation_sigma": 0.0042, "translation_sigma": 0.00125}

#: strays: the band below the leg tops the trails start in (m), the points per trail,
#: the trail lengths (m), their angle below the horizontal (deg) and the far-side
#: cluster's share of the added points.
STRAY_SEED_BAND = 0.15
STRAY_POINTS_PER_TRAIL = 8
STRAY_LENGTH = (0.10, 0.60)
STRAY_ELEVATION_DEG = (20.0, 70.0)
STRAY_CLUSTER_SHARE = 0.25


# ----------------------------------------------------------------------------- helpers
def leg_indices(schema: KeypointSchema = CATTLE) -> np.ndarray:
    """Indices of the leg tops: schema names containing "leg". SemkpError if none."""
    legs = np.array([j for j, n in enumerate(schema.names) if "leg" in n], np.int64)
    if legs.size == 0:
        raise SemkpError(f"keypoint schema {list(schema.names)} has no leg keypoint "
                         "(a name containing 'leg'), which strays and cut need")
    return legs


def drop_cameras(scan: Scan, ids: Sequence[int]) -> Scan:
    """The scan without the points of cameras `ids` (augment's dropout: `Scan.select`).
    Keypoint coordinates stay; a dropped keypoint vertex gets index -1."""
    ids = np.unique(np.asarray(list(ids), np.int64))
    if ids.size == 0:
        return scan
    return scan.select(camera_rows(ids, scan.camera) == ids.size)


def move_cameras(scan: Scan, rotations: Mapping[int, np.ndarray],
                 translations: Mapping[int, np.ndarray]) -> Scan:
    """Each listed camera's points moved rigidly, p -> R (p - c) + c + t, with R the
    rotation of its rotation vector (rad), c the centroid of its points and t (m): the
    calibration noise of `semkp.augment` (camera_affine). Keypoints do not move."""
    params = AugmentParams(rotations=dict(rotations), translations=dict(translations))
    A, b, row = camera_affine(scan.points.astype(np.float64), scan.camera, params)
    p = scan.points.astype(np.float64)
    q = np.einsum("nij,nj->ni", A[row], p) + b[row]
    return scan.replace(points=q.astype(np.float32), geodesic=None, normals=None)


def neighbourhood_counts(scan: Scan, radius: float = AFFECTED_RADIUS
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Points within `radius` (m) of each annotated keypoint, per camera.

    Returns (ids (C,) the scan's camera ids sorted, counts (m, C) int64)."""
    ids = np.unique(scan.camera)
    d2 = ((scan.points[None, :, :] - scan.keypoints[:, None, :]) ** 2).sum(-1)  # (m, n)
    near = d2 <= radius * radius
    row = camera_rows(ids, scan.camera)                                        # (n,)
    counts = np.stack([np.bincount(row[near[j]], minlength=ids.size)[:ids.size]
                       for j in range(scan.m)])  # loop over the m keypoints
    return ids, counts


def keypoint_cameras(scan: Scan, j: int, k: int, radius: float = AFFECTED_RADIUS) -> list[int]:
    """The k cameras holding the most points within `radius` of keypoint j (ties: the
    lower id); only cameras with at least one such point."""
    ids, counts = neighbourhood_counts(scan, radius)
    c = counts[j]
    order = np.lexsort((ids, -c))  # most points first, then the lower id
    return [int(ids[i]) for i in order[:k] if c[i] > 0]


def affected_by(scan: Scan, cameras: Sequence[int], radius: float = AFFECTED_RADIUS,
                share: float = AFFECTED_SHARE) -> np.ndarray:
    """(m,) bool: keypoints for which `cameras` held >= share of the points within
    radius (m) of the keypoint in `scan` (the clean scan)."""
    ids, counts = neighbourhood_counts(scan, radius)
    total = counts.sum(1)
    mine = counts[:, np.isin(ids, np.asarray(list(cameras), np.int64))].sum(1)
    return (total > 0) & (mine >= share * np.maximum(total, 1))


def random_unit(rng: np.random.Generator) -> np.ndarray:
    """A direction uniform on the sphere, (3,)."""
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


# ----------------------------------------------------------------------------- strays
def add_strays(scan: Scan, fraction: float, rng: np.random.Generator,
               schema: KeypointSchema = CATTLE, side_cameras: Sequence[int] | None = None
               ) -> Scan:
    """round(fraction * n) stray points appended below and beside the body.

    Real scans hold such points (0.4 % of their points lie more than 10 cm below the leg
    tops, some down to the floor, 1.2 m below the back): flying pixels at depth edges,
    which lie along the camera ray behind the edge, and glimpses of the far side under
    the belly. The construction, with z_leg the mean height of the annotated leg tops
    and the floor the lowest point of the scan:
      * trails (3/4 of the points): seeds drawn among the points in the band
        [z_leg - 0.15 m, z_leg] seen by side cameras; from each seed a straight ray
        outward (away from the body's median x, with a small spread along y) and
        downward at 20-70 deg below the horizontal, 0.1-0.6 m long but never below the
        floor; 8 points per trail at uniform distances 1 cm..length along it; each
        point takes its seed's camera id;
      * a far-side glimpse (1/4): one Gaussian cluster (sigma 3 cm across, 8 cm along
        the body, 3 cm in height) under the belly on a random side, 15-35 cm below
        z_leg, with the id of the side camera that sees most of the band on the OTHER
        side (it looks under the animal).
    Every added point lies below z_leg and above the floor. The scan's keypoints and
    keypoint indices are unchanged (the points are appended); geodesic, normals and
    curvature are dropped (the added points have none).
    """
    if not 0 <= fraction < 1:
        raise SemkpError(f"strays: fraction {fraction!r} must be in [0, 1)")
    n_add = int(round(fraction * scan.n))
    if n_add == 0 or scan.n == 0:
        return scan
    pts, cam = scan.points.astype(np.float64), scan.camera
    z_leg = float(scan.keypoints[leg_indices(schema), 2].mean())
    floor = float(pts[:, 2].min())
    cx = float(np.median(pts[:, 0]))
    band = (pts[:, 2] <= z_leg) & (pts[:, 2] >= z_leg - STRAY_SEED_BAND)
    if side_cameras is not None and (band & np.isin(cam, side_cameras)).any():
        band &= np.isin(cam, side_cameras)
    if not band.any():  # a cloud cut above its leg tops: its lowest points
        band = pts[:, 2] <= np.quantile(pts[:, 2], 0.05)
    cand = np.flatnonzero(band)

    n_cluster = int(round(STRAY_CLUSTER_SHARE * n_add))
    n_trail = n_add - n_cluster
    out_p, out_c = [], []
    if n_trail:
        n_trails = -(-n_trail // STRAY_POINTS_PER_TRAIL)
        seeds = rng.choice(cand, n_trails)
        side = np.where(pts[seeds, 0] >= cx, 1.0, -1.0)
        elev = np.radians(rng.uniform(*STRAY_ELEVATION_DEG, n_trails))
        yaw = rng.normal(0.0, 0.15, n_trails)
        dirs = np.stack([side * np.cos(elev) * np.cos(yaw), np.cos(elev) * np.sin(yaw),
                         -np.sin(elev)], axis=1)
        length = rng.uniform(*STRAY_LENGTH, n_trails)
        length = np.maximum(np.minimum(length, (pts[seeds, 2] - floor) / np.sin(elev)), 0.0)
        which = np.arange(n_trail) % n_trails
        s = 0.01 + rng.random(n_trail) * np.maximum(length[which] - 0.01, 0.0)
        s = np.minimum(s, length[which])  # a seed on the floor: its trail stays on it
        p = pts[seeds[which]] + s[:, None] * dirs[which]
        # guarantee "below the leg tops, above the floor" also for a seed at z_leg whose
        # trail was shortened to nothing by the floor
        p[:, 2] = np.clip(p[:, 2], floor, np.nextafter(z_leg, -np.inf))
        out_p.append(p)
        out_c.append(cam[seeds[which]])
    if n_cluster:
        s0 = 1.0 if rng.random() < 0.5 else -1.0
        x5, x95 = np.quantile(pts[:, 0], [0.05, 0.95])
        y25, y75 = np.quantile(pts[:, 1], [0.25, 0.75])
        centre = np.array([cx + s0 * 0.3 * (x95 - x5), rng.uniform(y25, y75),
                           max(z_leg - rng.uniform(0.15, 0.35), floor + 0.02)])
        p = centre + rng.normal(size=(n_cluster, 3)) * [0.03, 0.08, 0.03]
        p[:, 2] = np.clip(p[:, 2], floor, z_leg - 0.01)
        far = cand[np.where(pts[cand, 0] >= cx, 1.0, -1.0) == -s0]
        pool = cam[far] if far.size else cam[cand]
        vals, counts = np.unique(pool, return_counts=True)
        out_p.append(p)
        out_c.append(np.full(n_cluster, vals[np.argmax(counts)], np.int64))
    new_p = np.concatenate([scan.points, np.concatenate(out_p).astype(np.float32)])
    new_c = np.concatenate([cam, np.concatenate(out_c)])
    return scan.replace(points=new_p, camera=new_c, geodesic=None, normals=None,
                        curvature=None)


def cut_below(scan: Scan, depth: float, schema: KeypointSchema = CATTLE) -> Scan:
    """The scan without every point lower than (mean leg-top height - depth), depth in
    metres (the leg tops are the schema's names containing "leg", at their annotated
    coordinates); keypoint vertices are always kept."""
    z_cut = float(scan.keypoints[leg_indices(schema), 2].mean()) - float(depth)
    keep = scan.points[:, 2] >= z_cut
    kpi = scan.keypoint_index
    keep[kpi[kpi >= 0]] = True
    return scan.select(keep)


# ----------------------------------------------------------------------------- recalibrated
def read_residual(path: str | Path) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """A measured per-camera calibration residual: JSON {"cameras": {"ID": {"rotation":
    [rx, ry, rz] rad (rotation vector), "translation": [tx, ty, tz] m}}}."""
    path = Path(path).expanduser()
    try:
        raw = json.loads(path.read_text())
        cams = raw["cameras"]
        out = {int(k): (np.asarray(v["rotation"], np.float64).reshape(3),
                        np.asarray(v["translation"], np.float64).reshape(3))
               for k, v in cams.items()}
    except FileNotFoundError:
        raise SemkpError("calibration residual file not found", path) from None
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        raise SemkpError("calibration residual: expected JSON {\"cameras\": {\"ID\": "
                         "{\"rotation\": [3 rad], \"translation\": [3 m]}}} "
                         f"({type(e).__name__}: {e})", path) from None
    if not all(np.isfinite(r).all() and np.isfinite(t).all() for r, t in out.values()):
        raise SemkpError("calibration residual holds NaN or inf", path)
    return out


def recalibration(rng: np.random.Generator, cameras: Sequence[int],
                  rotation_sigma: float = RECALIBRATION_SIGMAS["rotation_sigma"],
                  translation_sigma: float = RECALIBRATION_SIGMAS["translation_sigma"]
                  ) -> tuple[dict, dict]:
    """Per-camera (rotations, translations) for `recalibrated`: i.i.d. normal rotation
    vector (rad) and translation (m) components, in the order of the sorted ids."""
    ids = np.unique(np.asarray(list(cameras), np.int64))
    rot = rng.normal(size=(ids.size, 3)) * rotation_sigma
    tr = rng.normal(size=(ids.size, 3)) * translation_sigma
    return dict(zip(ids.tolist(), rot)), dict(zip(ids.tolist(), tr))


def registration_error(scan: Scan, moved: Scan, max_gap: float = 0.01) -> np.ndarray:
    """Registration error between cameras after a per-camera motion, metres.

    For each point p of `scan` whose nearest point q from ANOTHER camera lies within
    `max_gap` (the overlap of two cameras' views), the error is |(p' - q') - (p - q)|
    with p', q' the same points in `moved` (same rows): how far the two cameras now
    disagree about that piece of surface. Returns the errors of all such points (k,)."""
    from scipy.spatial import cKDTree
    k = 8
    d, nb = cKDTree(scan.points).query(scan.points, k=k + 1)
    other = scan.camera[nb] != scan.camera[:, None]
    other &= d <= max_gap
    first = np.argmax(other, axis=1)
    has = other[np.arange(scan.n), first]
    rows = np.flatnonzero(has)
    q = nb[rows, first[rows]]
    before = scan.points[rows].astype(np.float64) - scan.points[q]
    after = moved.points[rows].astype(np.float64) - moved.points[q]
    return np.linalg.norm(after - before, axis=1)


# ----------------------------------------------------------------------------- specs
@dataclass(frozen=True)
class Fault:
    """One fault at one severity. `value` is the severity's number(s): k cameras, (deg,
    cm), a row name, a sigma scale, a fraction or a depth (m)."""
    name: str
    severity: str
    value: object
    level: int = 0            # the severity's position within its fault (table and plot order)


@dataclass
class Faulted:
    """One faulted input: the scan the model sees (keypoints: the clean annotated ones),
    the affected keypoints (m,) bool and what was done (for the per-instance CSV)."""
    scan: Scan
    affected: np.ndarray
    detail: str = ""


@dataclass
class FaultSettings:
    """What fault instances need besides the fault: the camera layout (for `row`), the
    keypoint schema, the affected rule and the recalibration residual."""
    layout: object = None                     # semkp.cameras.CameraLayout
    schema: KeypointSchema = CATTLE
    radius: float = AFFECTED_RADIUS
    share: float = AFFECTED_SHARE
    rotation_sigma: float = RECALIBRATION_SIGMAS["rotation_sigma"]
    translation_sigma: float = RECALIBRATION_SIGMAS["translation_sigma"]
    residual: dict | None = None              # camera id -> (rotation vector, translation)
    notes: dict = field(default_factory=dict)  # (fault name, severity) -> {note: count}

    def note(self, fault: Fault, text: str) -> None:
        d = self.notes.setdefault((fault.name, fault.severity), {})
        d[text] = d.get(text, 0) + 1


def _list(node, name: str, what: str) -> list:
    if node is None or isinstance(node, (str, bytes)) or not hasattr(node, "__iter__"):
        raise SemkpError(f"fault.{name}: expected a list of {what}, got {node!r}")
    return list(node)


def _number(v, name: str, lo: float, hi: float | None = None, what: str = "") -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or v < lo or (hi is not None and v > hi):
        rng = f"[{lo}, {'inf' if hi is None else hi}]"
        raise SemkpError(f"fault.{name}: {what or 'value'} {v!r} must be a number in {rng}")
    return float(v)


def fault_list(cfg: Mapping, selected="all") -> list[Fault]:
    """The faults and severities to run, from a fault config (conf/fault/default.yaml)
    and a selection ("all", a name, or a list of names). SemkpError on unknown names or
    bad severities."""
    if selected in (None, "all"):
        names = list(FAULTS)
    else:
        names = [selected] if isinstance(selected, str) else [str(s) for s in selected]
        names = [n.strip() for s in names for n in s.split(",") if n.strip()]
        bad = [n for n in names if n not in FAULTS]
        if bad or not names:
            raise SemkpError(f"faults: unknown fault '{bad[0] if bad else ''}'; expected "
                             f"'all' or some of {', '.join(FAULTS)}")
    out: list[Fault] = []
    for name in FAULTS:
        if name not in names:
            continue
        node = cfg.get(name) if cfg is not None else None
        if node is None:
            raise SemkpError(f"fault config has no '{name}' section (see conf/fault/default.yaml)")
        if name == "drop_random":
            for i, k in enumerate(_list(node.get("cameras"), name + ".cameras", "camera counts")):
                k = int(_number(k, name + ".cameras", 1, what="camera count"))
                out.append(Fault(name, f"{k} camera{'s' if k > 1 else ''}", k, i))
        elif name == "drop_keypoint":
            for i, k in enumerate(_list(node.get("cameras"), name + ".cameras", "camera counts")):
                k = int(_number(k, name + ".cameras", 1, what="camera count"))
                out.append(Fault(name, f"{k} camera{'s' if k > 1 else ''}", k, i))
        elif name == "kick":
            for i, sev in enumerate(_list(node.get("severities"), name + ".severities",
                                          "[degrees, cm] pairs")):
                sev = _list(sev, name + ".severities", "[degrees, cm] pairs")
                if len(sev) != 2:
                    raise SemkpError(f"fault.kick.severities: {sev!r} is not a [degrees, cm] pair")
                deg = _number(sev[0], name, 0, 180, "angle (deg)")
                cm = _number(sev[1], name, 0, what="shift (cm)")
                out.append(Fault(name, f"{deg:g} deg, {cm:g} cm", (deg, cm), i))
        elif name == "row":
            for i, r in enumerate(_list(node.get("rows"), name + ".rows", "row names")):
                out.append(Fault(name, str(r), str(r), i))
        elif name == "recalibrated":
            for i, s in enumerate(_list(node.get("scales", [1.0]), name + ".scales", "sigma scales")):
                s = _number(s, name + ".scales", 0, what="scale")
                label = "measured residual" if node.get("residual") else \
                    ("p95 ~7 mm" if s == 1 else f"{s:g} x p95 ~7 mm")
                out.append(Fault(name, label, s, i))
        elif name == "strays":
            for i, f in enumerate(_list(node.get("fractions"), name + ".fractions", "fractions")):
                f = _number(f, name + ".fractions", 0, 0.5, "fraction")
                out.append(Fault(name, f"{100 * f:g} %", f, i))
        elif name == "cut":
            for i, d in enumerate(_list(node.get("depths"), name + ".depths", "depths (m)")):
                d = _number(d, name + ".depths", -1, 2, "depth (m)")
                out.append(Fault(name, f"{100 * d:g} cm", d, i))
    return out


def settings_from_config(cfg: Mapping, layout=None, schema: KeypointSchema = CATTLE) -> FaultSettings:
    """FaultSettings from a fault config (its `affected` and `recalibrated` parts)."""
    aff = (cfg.get("affected") if cfg is not None else None) or {}
    rec = (cfg.get("recalibrated") if cfg is not None else None) or {}
    residual = rec.get("residual")
    return FaultSettings(
        layout=layout, schema=schema,
        radius=_number(aff.get("radius", AFFECTED_RADIUS), "affected.radius", 0, what="radius (m)"),
        share=_number(aff.get("share", AFFECTED_SHARE), "affected.share", 0, 1, "share"),
        rotation_sigma=_number(rec.get("rotation_sigma", RECALIBRATION_SIGMAS["rotation_sigma"]),
                               "recalibrated.rotation_sigma", 0, what="sigma (rad)"),
        translation_sigma=_number(rec.get("translation_sigma",
                                          RECALIBRATION_SIGMAS["translation_sigma"]),
                                  "recalibrated.translation_sigma", 0, what="sigma (m)"),
        residual=read_residual(residual) if residual not in (None, "") else None)


def fault_rng(seed: int, fault: Fault, scan_name: str) -> np.random.Generator:
    """The generator of one fault instance: (seed, fault, scan name), so a scan's draw
    does not depend on the order of scans or on which faults run, and the severities of
    one fault share their draws: the same camera kicked along the same axis and
    direction, harder; nested sets of dropped cameras; the same recalibration, scaled."""
    return np.random.default_rng([int(seed), FAULTS.index(fault.name),
                                  zlib.crc32(scan_name.encode())])


# ----------------------------------------------------------------------------- instances
def apply_fault(scan: Scan, fault: Fault, rng: np.random.Generator,
                settings: FaultSettings | None = None) -> list[Faulted]:
    """The faulted inputs of one clean scan (usually one; drop_keypoint: one per
    keypoint; none when the fault cannot apply, with a note in `settings.notes`)."""
    st = settings or FaultSettings()
    m = scan.m
    cams = np.unique(scan.camera)
    everyone, legs = np.ones(m, bool), np.zeros(m, bool)
    if fault.name in ("strays", "cut"):
        legs[leg_indices(st.schema)] = True
    name = fault.name
    if name == "drop_random":
        k = int(fault.value)
        if cams.size <= k:
            st.note(fault, f"skipped: the scan has only {cams.size} camera(s)")
            return []
        ids = np.sort(rng.permutation(cams)[:k])  # a prefix: k = 1 within k = 2 within k = 4
        return [Faulted(drop_cameras(scan, ids), affected_by(scan, ids, st.radius, st.share),
                        "cameras " + " ".join(map(str, ids)))]
    if name == "drop_keypoint":
        out = []
        for j in range(m):  # each keypoint occluded in turn
            ids = keypoint_cameras(scan, j, int(fault.value), st.radius)
            if not ids:
                st.note(fault, "skipped: no point within the radius of a keypoint")
                continue
            aff = np.zeros(m, bool)
            aff[j] = True
            out.append(Faulted(drop_cameras(scan, ids), aff,
                               f"{st.schema.names[j]}: cameras " + " ".join(map(str, ids))))
        return out
    if name == "kick":
        deg, cm = fault.value
        cam = int(rng.choice(cams))
        axis, direction = random_unit(rng), random_unit(rng)
        moved = move_cameras(scan, {cam: axis * math.radians(deg)}, {cam: direction * cm / 100.0})
        return [Faulted(moved, affected_by(scan, [cam], st.radius, st.share), f"camera {cam}")]
    if name == "row":
        if st.layout is None:
            raise SemkpError("fault row needs a camera layout (cameras=rig17)")
        if fault.value not in st.layout.rows:
            raise SemkpError(f"fault.row: unknown row '{fault.value}'; the layout has "
                             f"{', '.join(st.layout.rows)}")
        row_ids = np.asarray(st.layout.rows[fault.value], np.int64)
        present = row_ids[np.isin(row_ids, cams)]
        absent = row_ids[~np.isin(row_ids, cams)]
        if present.size == 0:
            st.note(fault, f"skipped: none of cameras {' '.join(map(str, row_ids))} in the scan")
            return []
        if absent.size:
            st.note(fault, f"cameras {' '.join(map(str, absent))} absent")
        return [Faulted(drop_cameras(scan, present),
                        affected_by(scan, present, st.radius, st.share),
                        "cameras " + " ".join(map(str, present)))]
    if name == "recalibrated":
        if st.residual is not None:
            rot = {c: r for c, (r, _) in st.residual.items() if c in set(cams.tolist())}
            tr = {c: t for c, (_, t) in st.residual.items() if c in set(cams.tolist())}
            detail = "measured residual"
        else:
            s = float(fault.value)
            rot, tr = recalibration(rng, cams, s * st.rotation_sigma, s * st.translation_sigma)
            detail = f"sigmas {s * st.rotation_sigma:.4g} rad, {s * st.translation_sigma:.4g} m"
        return [Faulted(move_cameras(scan, rot, tr), everyone.copy(), detail)]
    if name == "strays":
        side = st.layout.side_cameras if st.layout is not None else None
        out = add_strays(scan, float(fault.value), rng, st.schema, side)
        return [Faulted(out, legs, f"{out.n - scan.n} points added")]
    if name == "cut":
        out = cut_below(scan, float(fault.value), st.schema)
        return [Faulted(out, legs, f"{scan.n - out.n} points removed")]
    raise SemkpError(f"unknown fault '{name}'; expected one of {', '.join(FAULTS)}")
