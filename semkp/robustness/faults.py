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

This module holds the fault specs, their config and `apply_fault`; the edits are in
`semkp.robustness.camera_faults` (camera faults, the affected rule) and
`semkp.augment.below_legs` (strays, cut: shared with training's cloud-end augmentation),
and are re-exported here.
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from semkp.errors import SemkpError
# The edits themselves, re-exported here: semkp.robustness.faults stays the one import for callers.
from semkp.robustness.camera_faults import (AFFECTED_RADIUS, AFFECTED_SHARE, RECALIBRATION_SIGMAS,
                                 affected_by, drop_cameras, keypoint_cameras, move_cameras,
                                 neighbourhood_counts, random_unit, read_residual,
                                 recalibration, registration_error)
from semkp.augment.below_legs import (STRAY_CLUSTER_SHARE, STRAY_ELEVATION_DEG, STRAY_LENGTH,
                                STRAY_POINTS_PER_TRAIL, STRAY_SEED_BAND, add_strays, cut_below,
                                leg_indices)
from semkp.scan import CATTLE, KeypointSchema, Scan

#: The faults, in table order (their position also seeds their random draws).
FAULTS = ("drop_random", "drop_keypoint", "kick", "row", "recalibrated", "strays", "cut")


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
