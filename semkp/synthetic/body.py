"""Procedural cattle: a surface mesh and its 6 keypoints from one AnimalParams.

Built in the *animal frame* (metres): x lateral (right side at -x), y along the body
(head toward -y), z height above the floor; y = 0 at the fore-leg axis, x = 0 on the
midline. `place_in_rig` then applies the posture's yaw and offsets to reach the rig
frame of docs/RIG.md. Parts (each a closed lofted tube, see loft.py): trunk (superellipse
sections between a top line with withers, optional hump, loin, hips and rump, and a
belly line with brisket, belly sag and flank), four legs (upper and lower segments
hinged at the shoulder / hip), neck, head and tail.

Keypoints come from the same parameters: an anatomical target point per keypoint is
projected onto the surface by a ray (from the side for leg tops, from above for hip
and neck), so they lie on the mesh and a mirrored animal gets mirrored keypoints.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.interpolate import PchipInterpolator

from semkp.synthetic.loft import path_frames, resample_polyline, tube
from semkp.scan import CATTLE as SCHEMA  # the keypoints the synthetic animal is annotated with
from semkp.synthetic.params import LEG_FRONT, LEG_SIDE, LEGS, AnimalParams

TRUNK_STATIONS, TRUNK_AROUND, TRUNK_EXPONENT = 48, 48, 2.6
LIMB_STATIONS, LIMB_AROUND = 20, 16
#: Which leg of AnimalParams (0..3: LEG_SIDE / LEG_FRONT order) each leg-top keypoint tops.
LEG_OF_KEYPOINT = {f"{leg}_leg": i for i, leg in enumerate(LEGS)}
NECK_BASE_ELEVATION = 35.0   # degrees above horizontal at neck_pitch 0
HEAD_DROP = 85.0             # head axis below the neck axis, degrees


@dataclass
class Body:
    """mesh in the frame named by `frame`; keypoints (6,3) in the same frame."""
    mesh: trimesh.Trimesh
    keypoints: np.ndarray
    frame: str = "animal"


def _landmarks(p: AnimalParams) -> dict:
    """Named lengths along the body (animal frame, metres)."""
    L = p.body_length
    s = -0.17 * L                         # point of shoulder
    W0 = p.withers_height - p.hump_height  # withers without hump
    return dict(L=L, s=s, pin=s + L, y0=s - 0.06, y1=s + L + 0.07, yh=0.59 * L,
                W0=W0, H=p.hip_height, belly=W0 - p.chest_depth)


def trunk_profiles(p: AnimalParams, y: np.ndarray) -> dict:
    """Top line, belly line (heights, m) and half width (m) of the trunk at y (S,)."""
    k = _landmarks(p)
    L, s, pin, y0, y1, yh = k["L"], k["s"], k["pin"], k["y0"], k["y1"], k["yh"]
    W0, H, belly, sag = k["W0"], k["H"], k["belly"], p.belly_sag
    top = PchipInterpolator(
        [y0, s + 0.05, 0.04 * L, 0.30 * L, 0.50 * L, yh + 0.07, pin - 0.10, pin, y1],
        [W0 - 0.16, W0 - 0.04, W0, W0 - 0.015, 0.5 * (W0 + H) - 0.01, H, H - 0.03,
         H - 0.10, H - 0.22])(y)
    top = top + p.hump_height * np.exp(-((y - 0.02 * L) / 0.12) ** 2)
    bottom = PchipInterpolator(
        [y0, s + 0.04, 0.0, 0.30 * L, 0.48 * L, yh - 0.03, pin, y1],
        [belly + 0.22, belly + 0.10, belly + 0.01, belly - sag, belly - 0.8 * sag,
         belly + 0.01, H - 0.62, H - 0.45])(y)
    hs, hr, hh = p.shoulder_width / 2, p.rib_width / 2, p.hip_width / 2
    half = PchipInterpolator(
        [y0, s + 0.05, 0.0, 0.30 * L, 0.48 * L, yh + 0.05, pin, y1],
        [0.55 * hs, 0.9 * hs, hs, hr, 0.97 * hr, hh, 0.8 * hh, 0.6 * hh])(y)
    return dict(top=top, bottom=bottom, half_width=half)


def _trunk(p: AnimalParams):
    k = _landmarks(p)
    t = 0.5 * (1.0 - np.cos(np.pi * np.linspace(0.0, 1.0, TRUNK_STATIONS)))  # dense at ends
    y = k["y0"] + t * (k["y1"] - k["y0"])
    pr = trunk_profiles(p, y)
    # Superelliptic rounding of both ends (the brisket and the buttocks).
    end = np.clip(1.0 - np.abs(2.0 * t - 1.0) ** 8, 0.0, 1.0) ** (1.0 / 8.0)
    end = np.maximum(end, 0.05)
    centres = np.stack([np.zeros_like(y), y, 0.5 * (pr["top"] + pr["bottom"])], axis=1)
    S = len(y)
    u, v = np.tile([1.0, 0, 0], (S, 1)), np.tile([0, 0, 1.0], (S, 1))
    return tube(centres, u, v, pr["half_width"] * end, 0.5 * (pr["top"] - pr["bottom"]) * end,
                TRUNK_AROUND, TRUNK_EXPONENT, taper_top=0.3)


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def leg_knots(p: AnimalParams, leg: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Leg `leg` (params.LEGS order) as knots (K,3), section half-extents (K,2)
    (lateral, fore-aft) and its keypoint target (3,), all after swing and spread.
    The first knot is the hinge (inside the trunk)."""
    k = _landmarks(p)
    side, front = LEG_SIDE[leg], LEG_FRONT[leg]
    belly, H, W0, yh = k["belly"], k["H"], k["W0"], k["yh"]
    rc = p.cannon_diameter / 2
    if front:
        rf = p.forearm_diameter / 2
        x = side * (p.shoulder_width / 2 - 0.7 * rf)
        knee = 0.33 * W0
        knots = [(0.02, belly + 0.30), (0.0, belly), (0.0, knee + 0.07), (0.0, knee),
                 (0.0, 0.11), (-0.03, 0.0)]
        radii = [(1.3 * rf, 1.5 * rf), (1.0 * rf, 1.15 * rf), (0.7 * rf, 0.8 * rf),
                 (1.2 * rc, 1.3 * rc), (1.1 * rc, 1.2 * rc), (1.3 * rc, 1.5 * rc)]
        target = (0.0, belly - 0.02)                    # elbow, where the leg leaves the belly line
    else:
        rt = 0.8 * p.forearm_diameter                   # thigh half width
        x = side * (p.hip_width / 2 - 0.7 * rt)
        hock = 0.36 * H
        knots = [(yh + 0.14, H - 0.30), (yh + 0.10, belly + 0.05),
                 (yh + 0.12, 0.5 * (belly + hock)),
                 (yh + 0.16, hock), (yh + 0.08, 0.11), (yh + 0.05, 0.0)]
        radii = [(1.1 * rt, 0.22), (1.0 * rt, 0.17), (0.5 * rt, 0.08), (1.3 * rc, 1.5 * rc),
                 (1.1 * rc, 1.2 * rc), (1.3 * rc, 1.5 * rc)]
        target = (yh + 0.03, belly - 0.01)              # stifle / flank fold, lateral face
    pts = np.array([(x, yy, zz) for yy, zz in knots] + [(x, target[0], target[1])], float)
    hinge = pts[0].copy()
    swing = np.radians(p.leg_swing[leg])
    spread = np.arcsin(np.clip(p.leg_spread[leg] / max(hinge[2], 0.1), -0.5, 0.5))
    # + swing moves the foot toward -y (forward); + spread moves it outward (x * side).
    # R_x(-a) takes the downward leg (0,0,-1) to (0,-sin a,-cos a); R_y(-b) to (sin b,0,.).
    R = _rot_y(-side * spread) @ _rot_x(-swing)
    moved = hinge + (pts - hinge) @ R.T
    return moved[:-1], np.array(radii, float), moved[-1]


def _limb(knots: np.ndarray, radii: np.ndarray, n: int = LIMB_STATIONS):
    pts, rad = resample_polyline(knots, radii, n)
    u, v = path_frames(pts, up=np.array([1.0, 0.0, 0.0]))
    return tube(pts, u, v, rad[:, 0], rad[:, 1], LIMB_AROUND, 2.2)


NECK_SECTIONS = ((0.32, 0.5), (0.25, 0.36))  # (lateral, vertical) half-extents / neck diameter, root and poll
NECK_KEYPOINT_ARC = 0.35  # m along the neck axis from its root (0.12 m inside the trunk); neck_base_arc 0
#: With a neck base: the tube starts this far behind it along the axis (m).
NECK_ROOT_BEHIND_BASE = 0.10


def neck_axis(p: AnimalParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Neck root c0 (3,) (the axis point at arc 0), unit axis d (3,) toward the poll,
    lateral unit vector (3,) and the unit 'up' of the neck's sections (3,),
    perpendicular to d in the neck's vertical plane.

    neck_base_arc 0 (generator <= 4): the neck pivots about its root, 0.12 m inside the
    trunk below the withers' front, so raising the head swings the whole neck back over
    the fore legs (at +40 degrees its crest rises from above the fore-leg tops).
    neck_base_arc > 0: the neck pivots about its base, the crest point `neck_base`
    (fixed in the trunk, where the neutral neck's crest lies that far along the axis),
    as a real neck bends at the front of the shoulders: the root follows, inside the
    trunk or in front of the brisket."""
    el = np.radians(NECK_BASE_ELEVATION + p.neck_pitch)
    Rz = _rot_z(np.radians(p.neck_yaw))
    d = Rz @ np.array([0.0, -np.cos(el), np.sin(el)])
    lateral = Rz @ np.array([1.0, 0.0, 0.0])
    up = np.cross(d, lateral)
    c0 = _neutral_neck(p)[0]
    if p.neck_base_arc > 0:
        c0 = neck_base(p) - p.neck_base_arc * d - _neck_half_height(p, p.neck_base_arc) * up
    return c0, d, lateral, up


def _neck_length(p: AnimalParams) -> float:
    """Axis length of the neck tube from its root (the root lies 0.12 m inside the trunk
    in the neutral pose)."""
    return p.neck_length + 0.12


def _neck_half_height(p: AnimalParams, arc: float) -> float:
    """The neck section's vertical half extent (m) `arc` metres along the axis."""
    return float(np.interp(arc, [0.0, _neck_length(p)],
                           [NECK_SECTIONS[0][1] * p.neck_diameter, NECK_SECTIONS[1][1] * p.neck_diameter]))


def _neutral_neck(p: AnimalParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The neutral neck (pitch 0, yaw 0): its root (3,) inside the trunk below the
    withers' front, its unit axis (3,) and its sections' unit 'up' (3,)."""
    k = _landmarks(p)
    el = np.radians(NECK_BASE_ELEVATION)
    c0 = np.array([0.0, k["s"] + 0.12, k["W0"] - 0.5 * p.neck_diameter - 0.06])
    return c0, np.array([0.0, -np.cos(el), np.sin(el)]), np.array([0.0, np.sin(el), np.cos(el)])


def neck_base(p: AnimalParams) -> np.ndarray:
    """The base of the neck (3,), animal frame: the crest point `neck_base_arc` along the
    axis of the neutral neck (pitch 0, yaw 0), whatever the head does."""
    c0, d0, up0 = _neutral_neck(p)
    return c0 + p.neck_base_arc * d0 + _neck_half_height(p, p.neck_base_arc) * up0


def neck_and_head(p: AnimalParams):
    """Neck and head tubes: list of (vertices, faces). With a neck base (neck_base_arc >
    0) the tube starts NECK_ROOT_BEHIND_BASE behind it along the axis, so a lowered
    neck's root does not rise over the withers."""
    nd = p.neck_diameter
    el = np.radians(NECK_BASE_ELEVATION + p.neck_pitch)
    Rz = _rot_z(np.radians(p.neck_yaw))
    c0, d, lateral, _ = neck_axis(p)
    length = _neck_length(p)
    start = max(0.0, p.neck_base_arc - NECK_ROOT_BEHIND_BASE)     # 0 without a neck base
    c1 = c0 + length * d
    neck_knots = np.stack([c0 + start * d, c1])
    sections = np.array(NECK_SECTIONS) * nd                      # (root, poll) x (lateral, vertical)
    neck_rad = np.stack([sections[0] + (start / length) * (sections[1] - sections[0]), sections[1]])
    pts, rad = resample_polyline(neck_knots, neck_rad, 10)
    u, v = path_frames(pts, up=lateral)
    neck = tube(pts, u, v, rad[:, 0], rad[:, 1], 24, 2.3)
    eh = el - np.radians(HEAD_DROP)
    dh = Rz @ np.array([0.0, -np.cos(eh), np.sin(eh)])
    hw, hl = p.head_width, p.head_length
    head_knots = np.stack([c1 - 0.08 * dh, c1 + 0.35 * hl * dh, c1 + hl * dh])
    head_rad = np.array([[0.5 * hw, 0.55 * hw], [0.42 * hw, 0.5 * hw], [0.3 * hw, 0.4 * hw]])
    pts, rad = resample_polyline(head_knots, head_rad, 10)
    u, v = path_frames(pts, up=lateral)
    head = tube(pts, u, v, rad[:, 0], rad[:, 1], 20, 2.4)
    return [neck, head]


def _tail(p: AnimalParams):
    k = _landmarks(p)
    pin, y1, H = k["pin"], k["y1"], k["H"]
    knots = np.array([[0, pin - 0.10, H - 0.04], [0, y1 + 0.01, H - 0.20],
                      [0, y1 + 0.03, H - 0.55], [0, y1 + 0.01, 0.42]], float)
    radii = np.array([[0.035, 0.035], [0.028, 0.028], [0.022, 0.022], [0.04, 0.04]])
    pts, rad = resample_polyline(knots, radii, 14)
    u, v = path_frames(pts, up=np.array([1.0, 0.0, 0.0]))
    return tube(pts, u, v, rad[:, 0], rad[:, 1], 10, 2.0)


def body_mesh(p: AnimalParams) -> trimesh.Trimesh:
    """The animal's surface (animal frame), all parts concatenated (not booleaned)."""
    parts = [_trunk(p)] + [_limb(*leg_knots(p, i)[:2]) for i in range(4)] + neck_and_head(p)
    if p.has_tail:
        parts.append(_tail(p))
    verts, faces, off = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + off)
        off += len(v)
    return trimesh.Trimesh(np.concatenate(verts), np.concatenate(faces), process=False)


def keypoint_rays(p: AnimalParams) -> tuple[np.ndarray, np.ndarray]:
    """Ray origins and unit directions (6,3) whose first hits are the 6 keypoints, in
    CATTLE order: leg tops by horizontal rays from outside at the anatomical target
    (elbow / stifle on the belly line), hip and neck by vertical rays from above (the
    neck's base, with neck_base_arc > 0, by a ray along its crest's normal)."""
    k = _landmarks(p)
    m, at = SCHEMA.m, SCHEMA.names.index
    o, d = np.zeros((m, 3)), np.zeros((m, 3))
    for name, leg in LEG_OF_KEYPOINT.items():
        kp = at(name)
        target = leg_knots(p, leg)[2]
        side = LEG_SIDE[leg]
        o[kp] = (side * 2.0, target[1], target[2])
        d[kp] = (-side, 0.0, 0.0)
    # The hip keypoint: the top midline over the pelvis, hip_keypoint_behind the hip
    # joint line (yh). Real annotators put it ~16 cm behind the hind-leg tops
    # (docs/RIG.md). The default 0.15 m gives ~12 cm (v3: 0.10, 7.7 cm): 0.195 (16 cm) left
    # the hip unseen (> 2 cm from the cloud after 6 draws) in 11 of 26 scans.
    o[at("hip")] = (0.0, k["yh"] + p.hip_keypoint_behind, 3.0)
    # Neck, neck_base_arc 0 (generator <= 4): straight down onto the crest point
    # NECK_KEYPOINT_ARC along the neck (the crest vertex of that section; the trunk's top
    # if it still covers the crest). That point rides with the head: from 52 cm ahead of
    # the fore-leg tops at pitch -40 to 4 cm at +40, where the real annotation of a
    # raised head is 24 cm ahead ("the base of the neck", docs/RIG.md).
    c0, axis, _, up = neck_axis(p)
    d[at("hip")] = (0.0, 0.0, -1.0)
    if p.neck_base_arc > 0:
        # the base of the neck, fixed in the trunk: a ray onto it along the bisector of
        # the neutral and the actual crest normals (from above and behind for a raised
        # head, whose neck a vertical ray would meet higher up)
        n = _neutral_neck(p)[2] + up
        n /= np.linalg.norm(n)
        o[at("neck")], d[at("neck")] = neck_base(p) + 1.0 * n, -n
    else:
        crest = c0 + NECK_KEYPOINT_ARC * axis + _neck_half_height(p, NECK_KEYPOINT_ARC) * up
        o[at("neck")], d[at("neck")] = (crest[0], crest[1], 3.0), (0.0, 0.0, -1.0)
    return o, d


def first_hits(mesh: trimesh.Trimesh, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Exact (float64) first intersections of a few rays with the mesh, (k,3).

    Brute force over triangles (Moller-Trumbore, vectorised): used for the 6 keypoints,
    where float64 keeps a mirrored animal's keypoints mirrored to ~1e-12 m."""
    tri = mesh.vertices[mesh.faces]                       # (F,3,3)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    out = np.empty_like(origins, dtype=float)
    for i, (o, d) in enumerate(zip(origins, dirs)):      # 6 rays, each vectorised over F
        pv = np.cross(d, e2)
        det = np.einsum("fi,fi->f", e1, pv)
        ok = np.abs(det) > 1e-14
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tv = o - tri[:, 0]
        u = np.einsum("fi,fi->f", tv, pv) * inv
        qv = np.cross(tv, e1)
        v = (qv @ d) * inv
        t = np.einsum("fi,fi->f", e2, qv) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        if not hit.any():
            raise RuntimeError(f"keypoint ray {i} misses the body")  # a generator bug
        out[i] = o + t[hit].min() * d
    return out


KEYPOINT_MIRROR = SCHEMA.flip_permutation


def build_body(p: AnimalParams) -> Body:
    """Mesh and keypoints of one animal in the animal frame.

    The mesh's quads are split along one diagonal, so a mirrored animal's surface is
    not exactly the mirror image (up to ~0.2 mm between vertices). The keypoints are
    therefore symmetrised: the mean of this animal's ray hits and the mirrored hits of
    the mirrored animal, which makes left/right mirroring exact to rounding while
    staying within that fraction of a millimetre of the surface."""
    from semkp.synthetic.params import mirror_animal

    mesh = body_mesh(p)
    kp = first_hits(mesh, *keypoint_rays(p))
    q = mirror_animal(p)
    kq = first_hits(body_mesh(q), *keypoint_rays(q))[list(KEYPOINT_MIRROR)]
    kq[:, 0] *= -1.0
    return Body(mesh=mesh, keypoints=0.5 * (kp + kq), frame="animal")


def trunk_footprint(p: AnimalParams, n: int = 24) -> np.ndarray:
    """(2n, 2) x, y corners of the trunk's outline seen from above (animal frame)."""
    k = _landmarks(p)
    y = np.linspace(k["y0"], k["y1"], n)
    hw = trunk_profiles(p, y)["half_width"]
    return np.concatenate([np.stack([hw, y], 1), np.stack([-hw, y], 1)])


def rig_transform(p: AnimalParams, race_center_x: float, floor_z: float,
                  animal_y: float) -> np.ndarray:
    """4x4 animal frame -> rig frame: yaw about the mid-trunk, then the race offsets.
    The middle of the trunk (half way from the point of shoulder to the pin bone) lands
    at y = animal_y + forward_offset (yaw 0): the scan is taken when the animal stands
    at the rig's middle, so long and short animals spread both ways along the race."""
    k = _landmarks(p)
    pivot = np.array([0.0, 0.3 * k["L"], 0.0])
    middle = 0.5 * (k["s"] + k["pin"])
    dest = np.array([race_center_x + p.lateral_offset,
                     pivot[1] - middle + animal_y + p.forward_offset, floor_z])
    R = _rot_z(np.radians(p.yaw))
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = dest - R @ pivot
    return T


def fit_in_race(p: AnimalParams, race_half_width: float) -> AnimalParams:
    """Shrink yaw and lateral offset together until the trunk clears the walls by
    `race_half_width` (the race limits the yaw, docs/RIG.md). Symmetric in x."""
    k = _landmarks(p)
    fp = trunk_footprint(p)
    y = fp[:, 1] - 0.3 * k["L"]
    for _ in range(60):
        a = np.radians(p.yaw)
        x = p.lateral_offset + np.cos(a) * fp[:, 0] - np.sin(a) * y
        if np.abs(x).max() <= race_half_width or (p.yaw == 0 and p.lateral_offset == 0):
            return p
        p = p.replace(yaw=0.85 * p.yaw, lateral_offset=0.85 * p.lateral_offset)
        if abs(p.yaw) < 1e-3 and abs(p.lateral_offset) < 1e-4:
            p = p.replace(yaw=0.0, lateral_offset=0.0)
    return p


def place_in_rig(body: Body, T: np.ndarray) -> Body:
    """The body moved by the 4x4 transform T (animal -> rig frame)."""
    mesh = body.mesh.copy()
    mesh.apply_transform(T)
    kp = body.keypoints @ T[:3, :3].T + T[:3, 3]
    return Body(mesh=mesh, keypoints=kp, frame="rig")
