"""A data collection: one build of the rig, one calibration, one sensor condition and
one population of animals.

Between two real data collections the rig is taken down, moved and rebuilt, then
calibrated anew, and other animals pass (docs/RIG.md, "Data collections"). So every
parameter below is drawn once per collection from the config's `collection:` section,
which names each per-collection parameter and its spread:

- the rig as built: every camera moved by centimetres and degrees from the design
  (`build_*`), the lower rows' height (`lower_z`, how far down the legs they see; set
  for the herd, `lower_z_follow`), the
  background crop along the race (`box_y`) and the depth threshold of the side cameras
  (`depth_clamp_margin`);
- its calibration: the merge uses poses off the true ones by a residual of a few mm
  (`residual_*`), which gives the registration error between cameras;
- kicked cameras: with `kick_probability` a camera is knocked after calibration
  (`kick_*`), from a scan index drawn below `kick_onset` on;
- sensor conditions: depth noise, holes, flying pixels, missing frames (`*_scale`,
  `missing_frame_max`);
- the animals: every body-size mean shifted by a few per cent (`population_shift`),
  the hump and tail rates (`hump_shift`, `tail_shift`) and the posture ranges
  (`posture_scale`).

A collection is seeded by (seed, cohort, collection index) only; with
`scans_per_collection: 0` a cohort is one collection, with k > 0 scans i // k share one
(the domain-randomised preset draws many collections per cohort).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from semkp.cameras import CameraLayout
from semkp.synthetic.config import (AnimalRanges, GeneratorConfig, PostureRanges, RigConfig,
                                    SensorConfig)
from semkp.synthetic.params import SIZE_PARAMS
from semkp.synthetic.rig import Calibration, cohort_seed, nominal_rig, perturb

COLLECTION_STREAM = 0xC011EC7  # seed word of collection draws (not an animal index)
SCAN_CROP_STREAM = 0xC80B      # seed word of a scan's own crop ends (after its index)


@dataclass(frozen=True)
class Collection:
    """One data collection. `rig`, `sensor`, `animal`, `posture` are the config's
    sections with this collection's values; `calib` its poses; `drawn` the numbers
    drawn for it (JSON-able, written to calibration.json)."""
    cohort: str
    index: int
    calib: Calibration
    rig: RigConfig
    sensor: SensorConfig
    animal: AnimalRanges
    posture: PostureRanges
    layout: CameraLayout
    drawn: dict

    def max_depth(self) -> np.ndarray:
        """(k,) the front end's depth threshold per camera (m along the optical axis):
        a side camera keeps what lies before the race's centre plane (plus the margin),
        measured with its calibrated pose, so each keeps its own half of the race; the
        top camera keeps everything up to the sensor's range."""
        m = self.calib.merged
        fx = m.R[:, 0, 2]                                   # optical axis, x component
        with np.errstate(divide="ignore"):
            d = (self.rig.race_center_x - m.t[:, 0]) / fx
        clamp = d + np.where(m.row == 0, self.rig.depth_clamp_margin,
                             self.rig.depth_clamp_margin_upper)
        return np.where(m.side != 0, np.minimum(clamp, self.sensor.max_range),
                        self.sensor.max_range)


def scan_rig(g: GeneratorConfig, coll: "Collection", index: int) -> RigConfig:
    """The collection's rig with scan `index`'s own crop ends along the race: each end of
    the background crop moves by N(0, collection.scan_box_y) m for this scan, so how much
    of the head and the rump a scan keeps varies from scan to scan, not only between
    collections (real clouds run from 1.53 to 1.68 m along the race). Seeded by (seed,
    cohort, index) alone: the animal's own draws are untouched."""
    sd = g.collection.scan_box_y
    if sd <= 0:
        return coll.rig
    rng = np.random.default_rng(cohort_seed(g.seed, coll.cohort) + [int(index), SCAN_CROP_STREAM])
    lo, hi = np.add(coll.rig.box_y, rng.normal(size=2) * sd)
    return dataclasses.replace(coll.rig, box_y=(float(lo), float(max(hi, lo + 0.5))))


def collection_of(g: GeneratorConfig, index: int) -> int:
    """Collection index of scan `index` of a cohort."""
    k = g.collection.scans_per_collection
    return index // k if k > 0 else 0


def _lognormal(rng: np.random.Generator, sd: float) -> float:
    return float(np.exp(rng.normal() * sd))


def herd_leg_top(a: AnimalRanges) -> float:
    """Height above the floor (m) of the mean animal's leg tops: the belly line,
    withers (without hump) minus chest depth (semkp.synthetic.body's landmarks)."""
    return a.hip_height[0] * a.withers_ratio[0] - a.chest_depth[0]


def _raise_row(cal: Calibration, row: int, dz: float) -> Calibration:
    """The calibration with every camera of `row` moved up by dz (m) in all its poses:
    designed, built, calibrated and kicked."""
    up = np.where(cal.nominal.row == row, dz, 0.0)[:, None] * np.array([0.0, 0.0, 1.0])
    lift = lambda r: dataclasses.replace(r, t=r.t + up)
    return dataclasses.replace(cal, nominal=lift(cal.nominal), true=lift(cal.true),
                               merged=lift(cal.merged), kicked_t=cal.kicked_t + up)


def draw_collection(g: GeneratorConfig, cohort: str, k: int = 0) -> Collection:
    """Collection k of `cohort` (deterministic for g.seed). Every number is drawn in a
    fixed order whatever the spreads are, so changing one spread leaves the others'
    draws alone."""
    c = g.collection
    layout = CameraLayout.from_config(g.cameras)
    rng = np.random.default_rng(cohort_seed(g.seed, cohort) + [COLLECTION_STREAM, int(k)])
    # rig as built, and its coverage
    lower_dz = rng.normal() * c.lower_z
    box_dy = rng.normal(size=2) * c.box_y
    clamp = max(0.0, g.rig.depth_clamp_margin + rng.normal() * c.depth_clamp_margin)
    rig = dataclasses.replace(g.rig, lower_z=g.rig.lower_z + lower_dz,
                              box_y=tuple(float(b) for b in np.add(g.rig.box_y, box_dy)),
                              depth_clamp_margin=clamp)
    nominal = nominal_rig(rig, layout)
    n = len(nominal.t)
    true = perturb(nominal, rng, c.build_rotation, c.build_translation)
    merged = perturb(true, rng, c.residual_rotation, c.residual_translation)
    kicked = perturb(true, rng, c.kick_rotation, c.kick_translation)
    is_kicked = rng.random(n) < c.kick_probability
    onset = rng.integers(0, max(c.kick_onset, 1), n)
    kick_from = np.where(is_kicked, onset, -1).astype(np.int64)
    calib = Calibration(nominal=nominal, true=true, merged=merged,
                        kicked_R=np.where(is_kicked[:, None, None], kicked.R, true.R),
                        kicked_t=np.where(is_kicked[:, None], kicked.t, true.t),
                        kick_from=kick_from)
    # sensor conditions
    s = g.sensor
    noise, holes, flying = (_lognormal(rng, c.noise_scale), _lognormal(rng, c.hole_scale),
                            _lognormal(rng, c.flying_scale))
    missing = float(rng.uniform(0.0, c.missing_frame_max))
    sensor = dataclasses.replace(
        s, subpixel=s.subpixel * noise, patch_fraction=min(s.patch_fraction * holes, 0.5),
        flying_probability=min(s.flying_probability * flying, 0.95),
        missing_frame_probability=min(s.missing_frame_probability + missing, 0.5))
    # the animals
    a = g.animal
    shift = 1.0 + rng.normal(size=len(SIZE_PARAMS)) * c.population_shift
    hump, tail = rng.normal() * c.hump_shift, rng.normal() * c.tail_shift
    sizes = {p: tuple(v * f for v in getattr(a, p)) for p, f in zip(SIZE_PARAMS, shift)}
    animal = dataclasses.replace(
        a, hump_probability=float(np.clip(a.hump_probability + hump, 0.0, 1.0)),
        tail_probability=float(np.clip(a.tail_probability + tail, 0.0, 1.0)), **sizes)
    # every range rescaled (the gait's coupling is not a range: kept, and drawing nothing
    # for it keeps the collections of configs without it as they were)
    pf = {f.name: getattr(g.posture, f.name) * _lognormal(rng, c.posture_scale)
          for f in dataclasses.fields(PostureRanges) if f.name != "gait_coupling"}
    posture = PostureRanges(**pf, gait_coupling=g.posture.gait_coupling)
    # The crew sets the lower rows for the herd at hand: they follow its mean leg-top
    # height (a share lower_z_follow of its change). A translation of the design moves
    # every pose of the camera alike (perturb adds to t), so the draws above stand.
    follow = c.lower_z_follow * (herd_leg_top(animal) - herd_leg_top(a))
    if follow:
        rig = dataclasses.replace(rig, lower_z=rig.lower_z + follow)
        calib = _raise_row(calib, row=0, dz=follow)
    drawn = {"lower_z": rig.lower_z, "lower_z_follow": follow, "box_y": list(rig.box_y),
             "depth_clamp_margin": rig.depth_clamp_margin,
             "kicked_cameras": {int(i): int(kick_from[i]) for i in np.flatnonzero(is_kicked)},
             "noise_scale": noise, "hole_scale": holes, "flying_scale": flying,
             "missing_frame_probability": sensor.missing_frame_probability,
             "size_shift": dict(zip(SIZE_PARAMS, (shift - 1.0).tolist())),
             "hump_probability": animal.hump_probability,
             "tail_probability": animal.tail_probability, "posture": pf}
    return Collection(cohort=cohort, index=int(k), calib=calib, rig=rig, sensor=sensor,
                      animal=animal, posture=posture, layout=layout, drawn=drawn)
