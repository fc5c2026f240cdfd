"""Per-animal parameters: body shape and posture, drawn from the config's ranges.

Legs are ordered like the keypoints that sit on them:
`LEGS = (right_rear, right_front, left_front, left_rear)`; mirroring the animal in x
swaps them by `LEG_MIRROR = (3, 2, 1, 0)`. The right side is -x (docs/RIG.md).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from semkp.synthetic.config import AnimalRanges, PostureRanges

LEGS = ("right_rear", "right_front", "left_front", "left_rear")
LEG_SIDE = np.array([-1.0, -1.0, 1.0, 1.0])       # sign of x of each leg
LEG_FRONT = np.array([False, True, True, False])  # fore legs
LEG_MIRROR = (3, 2, 1, 0)
#: Each leg's moment in the stride of a walk (fractions of the stride, LEGS order): the
#: lateral sequence of a walking cow, left hind, left fore, right hind, right fore, a
#: quarter stride apart, so the two fore legs swing in antiphase, as do the two hind legs.
WALK_PHASE = np.array([0.5, 0.75, 0.25, 0.0])

MIN_LEG_SHARE = 0.30  # belly line at least this share of the hip height above the floor

# Lengths that scale with the animal's frame size and share its common factor.
SIZE_PARAMS = ("hip_height", "body_length", "chest_depth", "rib_width", "hip_width",
                "shoulder_width", "forearm_diameter", "cannon_diameter", "neck_length",
                "neck_diameter", "head_length", "head_width")


@dataclass(frozen=True)
class AnimalParams:
    """One animal. Lengths in metres, angles in degrees.

    Shape: the body dimensions of docs/RIG.md (`withers_height` already includes the hump).
    Posture: `leg_swing` (4,) fore(+, toward -y)/aft, `leg_spread` (4,) outward foot
    displacement, neck pitch (+ raises the head) and yaw (+ turns the head to +x),
    whole-body `yaw` (about z, + turns the head toward +x), `lateral_offset` (+x) and
    `forward_offset` (+y) in the race.
    """
    hip_height: float
    withers_height: float
    body_length: float
    chest_depth: float
    rib_width: float
    hip_width: float
    shoulder_width: float
    forearm_diameter: float
    cannon_diameter: float
    neck_length: float
    neck_diameter: float
    head_length: float
    head_width: float
    belly_sag: float
    hump_height: float
    has_tail: bool
    leg_swing: tuple
    leg_spread: tuple
    neck_pitch: float
    neck_yaw: float
    yaw: float
    lateral_offset: float
    forward_offset: float
    hip_keypoint_behind: float = 0.10  # annotation rule: hip keypoint behind the hip joint line, m
    neck_base_arc: float = 0.0  # > 0: the neck bends at its base (body.neck_base), the neck keypoint there

    def replace(self, **kw) -> "AnimalParams":
        return dataclasses.replace(self, **kw)


def _clipped_normal(rng: np.random.Generator, spec: tuple, z: float, spread: float,
                    margin: float) -> float:
    """mean + z * spread * (high - low), clipped to [low, high] widened by margin * range."""
    mean, lo, hi = spec
    span = hi - lo
    return float(np.clip(mean + z * spread * span, lo - margin * span, hi + margin * span))


def sample_animal(rng: np.random.Generator, shape: AnimalRanges,
                  posture: PostureRanges) -> AnimalParams:
    """Draw one animal. The draw order is fixed, so one generator state gives one animal."""
    rho = shape.size_correlation
    common = rng.standard_normal()
    own = rng.standard_normal(len(SIZE_PARAMS))
    z = rho * common + np.sqrt(1.0 - rho * rho) * own
    draw = lambda spec, zi: _clipped_normal(rng, spec, zi, shape.spread, shape.clip_margin)
    size = {name: draw(getattr(shape, name), float(zi)) for name, zi in zip(SIZE_PARAMS, z)}
    withers_ratio = draw(shape.withers_ratio, rng.standard_normal())
    # A deep chest on short legs leaves no leg below the belly (the hind leg's knots then
    # fold and its keypoint ray misses the body): keep MIN_LEG_SHARE of the hip height
    # below the belly line. Only herds drawn past the default's ranges reach it (the
    # default's lowest draw is 0.33).
    w0 = size["hip_height"] * withers_ratio
    size["chest_depth"] = min(size["chest_depth"], w0 - MIN_LEG_SHARE * size["hip_height"])
    belly_sag = max(0.0, draw(shape.belly_sag, rng.standard_normal()))
    has_hump = rng.random() < shape.hump_probability
    hump = float(rng.uniform(*shape.hump_height)) if has_hump else 0.0
    has_tail = bool(rng.random() < shape.tail_probability)
    u = lambda half, n=None: rng.uniform(-half, half, n)
    swing = u(posture.leg_swing, 4)
    if posture.gait_coupling > 0:  # one draw more only then: other configs' streams stay
        walk = posture.leg_swing * np.sin(2.0 * np.pi * (rng.random() + WALK_PHASE))
        swing = (1.0 - posture.gait_coupling) * swing + posture.gait_coupling * walk
    return AnimalParams(
        withers_height=size["hip_height"] * withers_ratio + hump, belly_sag=belly_sag,
        hump_height=hump, has_tail=has_tail,
        leg_swing=tuple(float(v) for v in swing),
        leg_spread=tuple(float(v) for v in u(posture.leg_spread, 4)),
        neck_pitch=posture.neck_pitch_center + float(u(posture.neck_pitch)),
        neck_yaw=float(u(posture.neck_yaw)),
        yaw=posture.yaw_center + float(u(posture.yaw)),
        lateral_offset=posture.lateral_center + float(u(posture.lateral_offset)),
        forward_offset=float(u(posture.forward_offset)),
        hip_keypoint_behind=shape.hip_keypoint_behind, neck_base_arc=shape.neck_base_arc, **size)


def mirror_animal(p: AnimalParams) -> AnimalParams:
    """The animal mirrored in x about the race centre line: left and right legs swap
    their posture, and every x-odd quantity (yaws, lateral offset) changes sign."""
    perm = list(LEG_MIRROR)
    return p.replace(leg_swing=tuple(p.leg_swing[i] for i in perm),
                     leg_spread=tuple(p.leg_spread[i] for i in perm),
                     neck_yaw=-p.neck_yaw, yaw=-p.yaw, lateral_offset=-p.lateral_offset)
