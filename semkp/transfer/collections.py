"""The transfer benchmark's test collections: each moves one factor beyond the range of
the training collection, about as far as real herds and rigs differ; the `compound` ones
move several of them at once, as a real herd on a real rig differs in all together.

A factor is an edit of the generator config (a plain dict, semkp.synthetic's
`GeneratorConfig.to_dict()`) of the base preset; its collection is that config's `test`
cohort with `n` animals. The animals are the same draws as the base's test cohort (the
generator seeds each by cohort and index), so a factor's effect is measured on the same
animals, paired. `in_distribution` is the base itself: the denominator of every ratio.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Callable

from semkp.errors import SemkpError

#: The collection every ratio is taken against.
REFERENCE = "in_distribution"


@dataclass(frozen=True)
class Factor:
    name: str
    group: str          # herd | posture | rig | randomized
    what: str           # one line for the report
    edit: Callable[[dict], None]
    preset: str | None = None  # another generator preset as the base (randomized)


def _scale(section: str, keys: tuple, k: float) -> Callable[[dict], None]:
    """[mean, low, high] draws of `keys` times k: the whole range moves, so most animals
    lie beyond the training herd's range."""
    def edit(g: dict) -> None:
        for key in keys:
            g[section][key] = [v * k for v in g[section][key]]
    return edit


def _set(**values) -> Callable[[dict], None]:
    """Dotted keys (section__key) set to values."""
    def edit(g: dict) -> None:
        for dotted, v in values.items():
            section, key = dotted.split("__")
            g[section][key] = v
    return edit


def _both(*edits) -> Callable[[dict], None]:
    def edit(g: dict) -> None:
        for e in edits:
            e(g)
    return edit


def _crop(delta: float) -> Callable[[dict], None]:
    """The background crop's ends moved outwards by delta metres (more head and rump
    kept when > 0, less when < 0)."""
    def edit(g: dict) -> None:
        lo, hi = g["rig"]["box_y"]
        g["rig"]["box_y"] = [lo - delta, hi + delta]
    return edit


def _lower_rows(dz: float) -> Callable[[dict], None]:
    def edit(g: dict) -> None:
        g["rig"]["lower_z"] = g["rig"]["lower_z"] + dz
    return edit


def _times(section: str, key: str, k: float) -> Callable[[dict], None]:
    def edit(g: dict) -> None:
        g[section][key] = g[section][key] * k
    return edit


WIDTH_DEPTH = ("rib_width", "hip_width", "shoulder_width", "chest_depth")
#: The walk's coupled swings (semkp.synthetic.params: gait_coupling 1) at 1.2x the base's
#: swing range (17.5 -> 21 deg in the default's config): each leg at A sin(stride moment +
#: its quarter), so at every moment two legs are at A / sqrt 2 or beyond. The collection's
#: posture jitter multiplies every range alike: in the default's test collection A is
#: 25.0 deg, so two legs are 17.7-25 deg from vertical, where the in-distribution
#: collection's legs swing within 20.9 each on its own and the training collection's
#: within 18.2 (the race's walking cattle: 15-20). The coupling takes one draw more, so
#: these animals' later posture draws (neck, yaw, offsets) differ from the reference's;
#: their bodies are the same.
STRIDE = _both(_times("posture", "leg_swing", 1.2), _set(posture__gait_coupling=1.0))
#: The single factors each compound one is made of, by name (their edits, in this order).
HERD = ("hip_height_up", "length_up", "shape_family")
RIG = ("crop_more", "lower_rows_down", "noise_x2", "recalibrated")
POSTURE = ("head_raised", "yaw_10", "off_centre")


def _edits(*names: str) -> Callable[[dict], None]:
    """The edits of the named factors (defined above the compound ones), one after another."""
    def edit(g: dict) -> None:
        for n in names:
            BY_NAME[n].edit(g)
    return edit

FACTORS: tuple[Factor, ...] = (
    Factor(REFERENCE, "reference", "the training generator's own test collection", lambda g: None),
    # herd
    Factor("hip_height_up", "herd", "hip height +10 % (the whole range)", _scale("animal", ("hip_height",), 1.10)),
    Factor("hip_height_down", "herd", "hip height -10 %", _scale("animal", ("hip_height",), 0.90)),
    Factor("width_depth_up", "herd", "trunk width, hip/shoulder width and chest depth +10 %",
           _scale("animal", WIDTH_DEPTH, 1.10)),
    Factor("width_depth_down", "herd", "trunk width, hip/shoulder width and chest depth -10 %",
           _scale("animal", WIDTH_DEPTH, 0.90)),
    Factor("length_up", "herd", "body length +10 %", _scale("animal", ("body_length",), 1.10)),
    Factor("length_down", "herd", "body length -10 %", _scale("animal", ("body_length",), 0.90)),
    Factor("shape_family", "herd", "another build: rump +15 % wider, trunk +10 % wider, brisket "
           "+10 % deeper, belly 8-12 cm below the chest floor",
           _both(_scale("animal", ("hip_width",), 1.15), _scale("animal", ("rib_width", "chest_depth"), 1.10),
                 _set(animal__belly_sag=[0.10, 0.08, 0.12]))),
    # posture
    Factor("head_raised", "posture", "neck pitched up 30-40 deg (head ~15-25 cm above the neck base; "
           "beyond v3's training range, inside v4's -30..+40)",
           _set(posture__neck_pitch=5.0, posture__neck_pitch_center=35.0)),
    Factor("head_lowered", "posture", "neck pitched down 30-40 deg (beyond v3's and v4's -30; "
           "inside the default's -40..+40 since 2026-12-21)",
           _set(posture__neck_pitch=5.0, posture__neck_pitch_center=-35.0)),
    Factor("yaw_10", "posture", "whole body yawed 8-12 deg (the race permitting)",
           _set(posture__yaw=2.0, posture__yaw_center=10.0)),
    Factor("off_centre", "posture", "standing 8-12 cm off the race centre (the race permitting)",
           _set(posture__lateral_offset=0.02, posture__lateral_center=0.10)),
    Factor("stride_long", "posture", "the four legs of one walk at 1.2x the swing range: two legs "
           "17.7-25 deg from vertical at every moment in the default's test collection (in "
           "distribution: each leg on its own within 20.9, training 18.2; the race 15-20)", STRIDE),
    # what the rig sees
    Factor("crop_more", "rig", "the background crop keeps 15 cm more of the head and the rump", _crop(0.15)),
    Factor("crop_less", "rig", "the background crop keeps 15 cm less of the head and the rump", _crop(-0.15)),
    Factor("lower_rows_up", "rig", "lower camera rows 5 cm higher (no leg below the leg tops)", _lower_rows(0.05)),
    Factor("lower_rows_down", "rig", "lower camera rows 5 cm lower (~20 cm of leg below the leg tops)",
           _lower_rows(-0.05)),
    Factor("far_side", "rig", "side cameras keep depth 20 cm past the race centre: far-side "
           "glimpses under the brisket", _set(rig__depth_clamp_margin=0.20)),
    Factor("noise_x2", "rig", "depth noise x2 (subpixel 0.16)", _times("sensor", "subpixel", 2.0)),
    Factor("recalibrated", "rig", "a new calibration with twice the residual (registration p95 ~15 mm)",
           _both(_times("collection", "residual_rotation", 2.0),
                 _times("collection", "residual_translation", 2.0))),
    Factor("kicked_camera", "rig", "cameras kicked after calibration (1 deg / 1 cm sd, ~2 of 17 per "
           "collection of 4 scans)", _set(collection__kick_probability=0.12, collection__kick_onset=0,
                                         collection__scans_per_collection=4)),
    # compound: several factors at once, as a real herd on a real rig differs in all of
    # them together; each part moves as far as its own factor above
    Factor("compound_herd_rig", "compound", "another herd on another rig: " + " + ".join(HERD + RIG),
           _edits(*HERD, *RIG)),
    Factor("compound_posture", "compound", "another way of standing: " + " + ".join(POSTURE),
           _edits(*POSTURE)),
    Factor("compound_all", "compound", "all of them at once: " + " + ".join(HERD + RIG + POSTURE + ("stride_long",)),
           _edits(*HERD, *RIG, *POSTURE, "stride_long")),
    Factor("randomized", "randomized", "the randomised preset's test collection (many rig builds, "
           "sensors and herds)", lambda g: None, preset="randomized"),
)

BY_NAME = {f.name: f for f in FACTORS}


def pick(names) -> list[Factor]:
    """Factors by name (all when `names` is empty or 'all'); the reference is always first."""
    if not names or names in ("all", ["all"]):
        return list(FACTORS)
    names = [n.strip() for n in (names.split(",") if isinstance(names, str) else names) if n.strip()]
    unknown = [n for n in names if n not in BY_NAME]
    if unknown:
        raise SemkpError(f"transfer: unknown factor {unknown[0]}; expected one of {', '.join(BY_NAME)}")
    out = [BY_NAME[REFERENCE]] + [BY_NAME[n] for n in names if n != REFERENCE]
    return out


def collection_config(factor: Factor, base: dict, presets: Callable[[str], dict], n: int) -> dict:
    """The generator config (plain dict) of a factor's collection of n test animals."""
    g = copy.deepcopy(presets(factor.preset) if factor.preset else base)
    factor.edit(g)
    g["cohorts"] = {"test": int(n)}
    return g
