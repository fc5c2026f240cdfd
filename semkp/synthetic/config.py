"""The generator config: typed, validated sections read from a mapping (a Hydra node).

`conf/synthetic/default.yaml` is the single source of the values; this module only
checks them. Unknown and missing keys, wrong types and impossible values raise
`SemkpError` with the dotted key, so a typo in an override never silently falls back
to a default.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

from semkp.errors import SemkpError

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"


@dataclass(frozen=True)
class AnimalRanges:
    """Shape draws: each `[mean, low, high]` in metres (ratios for `withers_ratio`),
    drawn as a normal of sd `spread * (high - low)` about the mean, clipped to the range
    widened by `clip_margin * (high - low)` at each end. `hip_keypoint_behind`: where
    the hip keypoint is annotated, metres behind the body model's hip joint line (an
    annotation rule, docs/RIG.md's keypoint table)."""
    size_correlation: float
    spread: float
    clip_margin: float
    hip_keypoint_behind: float
    hip_height: tuple
    withers_ratio: tuple
    body_length: tuple
    chest_depth: tuple
    rib_width: tuple
    hip_width: tuple
    shoulder_width: tuple
    forearm_diameter: tuple
    cannon_diameter: tuple
    neck_length: tuple
    neck_diameter: tuple
    head_length: tuple
    head_width: tuple
    belly_sag: tuple
    hump_probability: float
    hump_height: tuple
    tail_probability: float
    # 0 (generator <= 4): the neck pivots about its root inside the trunk and its
    # keypoint rides 0.35 m along it; > 0: the neck bends at its base, the crest point
    # this far (m) along the neutral neck's axis, and the neck keypoint is that point
    # (docs/RIG.md: "the base of the neck"; semkp.synthetic.body.neck_base)
    neck_base_arc: float = 0.0


@dataclass(frozen=True)
class PostureRanges:
    """Posture draws, uniform in +-value (degrees or metres), around the optional
    centres (0 when absent: a posture beyond the herd's, for the transfer benchmark's
    collections, semkp.transfer). A centre at 0 is left out of the digest, so configs
    without centres keep their cache folders."""
    leg_swing: float
    leg_spread: float
    neck_pitch: float
    neck_yaw: float
    yaw: float
    lateral_offset: float
    forward_offset: float
    neck_pitch_center: float = 0.0   # degrees, + raises the head
    yaw_center: float = 0.0          # degrees, + turns the head toward +x
    lateral_center: float = 0.0      # metres, + towards +x
    # 0: each leg's swing drawn on its own; 1: the four swings of one walk (the lateral
    # sequence, a random moment of the stride; semkp.synthetic.params.WALK_PHASE);
    # between: a blend. Not a range: no collection rescales it
    gait_coupling: float = 0.0


@dataclass(frozen=True)
class RigConfig:
    """Race and camera layout in the rig frame (metres, degrees)."""
    race_center_x: float
    race_width: float
    floor_z: float
    animal_y: float
    center_y: float
    camera_spacing: float
    side_x: float
    lower_z: float
    lower_pitch: float
    upper_z: float
    upper_pitch: float
    top_z: float
    top_y: float
    kickboard_height: float
    rail_z: float
    box_margin: float
    floor_margin: float
    box_y: tuple
    depth_clamp_margin: float
    depth_clamp_margin_upper: float


@dataclass(frozen=True)
class CollectionConfig:
    """Spreads of the per-collection draws (semkp.synthetic.collection): sds unless
    said otherwise; degrees, metres, or of the log of a multiplier (`*_scale`)."""
    scans_per_collection: int
    build_rotation: float
    build_translation: float
    residual_rotation: float
    residual_translation: float
    kick_probability: float
    kick_rotation: float
    kick_translation: float
    kick_onset: int
    lower_z: float
    lower_z_follow: float
    box_y: float
    scan_box_y: float
    depth_clamp_margin: float
    noise_scale: float
    hole_scale: float
    flying_scale: float
    missing_frame_max: float
    population_shift: float
    hump_shift: float
    tail_shift: float
    posture_scale: float


@dataclass(frozen=True)
class SensorConfig:
    """D435 depth-mode model and its artefacts."""
    width: int
    height: int
    focal_848: float
    noise_focal_px: float
    baseline: float
    subpixel: float
    min_range: float
    max_range: float
    grazing: tuple
    patch_fraction: float
    patch_cell: int
    pixel_dropout_side: float
    pixel_dropout_top: float
    edge_jump: float
    flying_probability: float
    flying_max_trail: float
    missing_frame_probability: float


@dataclass(frozen=True)
class FilterConfig:
    """Outlier filters of the merged cloud (ROR then SOR) and the pre-filter subset."""
    max_points: int
    ror_radius: float
    ror_min_neighbors: int
    sor_k: int
    sor_std_ratio: float
    max_keypoint_gap: float


@dataclass(frozen=True)
class PreprocessConfig:
    """Arguments of semkp.preprocess.preprocess_folder."""
    max_snap_distance: float
    t_coef: float
    target_form: str
    eps: float


@dataclass(frozen=True)
class GeneratorConfig:
    version: int
    seed: int
    n_points: int
    cohorts: tuple          # ((name, count), ...) in config order
    animal: AnimalRanges
    posture: PostureRanges
    rig: RigConfig
    cameras: dict           # camera layout rows -> ids (semkp.cameras.CameraLayout)
    collection: CollectionConfig
    sensor: SensorConfig
    filter: FilterConfig
    preprocess: PreprocessConfig

    def to_dict(self) -> dict:
        """Plain nested dict (JSON-able), the inverse of `parse_config`."""
        d = dataclasses.asdict(self)
        d["cohorts"] = {k: v for k, v in self.cohorts}
        for section, cls in (("posture", PostureRanges), ("animal", AnimalRanges)):
            for f in fields(cls):  # optional fields at their neutral default: left out
                if f.default is not dataclasses.MISSING and d[section][f.name] == f.default:
                    del d[section][f.name]
        return _jsonable(d)

    def digest(self) -> str:
        """Stable 16-hex key of the config (the cache folder name)."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


def _as_containers(cfg: Any) -> Any:
    """A Hydra/OmegaConf node or mapping -> plain dicts and lists."""
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf
        if isinstance(cfg, (DictConfig, ListConfig)):
            return OmegaConf.to_container(cfg, resolve=True)
    except ImportError:  # pragma: no cover - omegaconf is a dependency
        pass
    return cfg


def _value(v: Any, typ: type | str, key: str) -> Any:
    typ = typ if isinstance(typ, str) else typ.__name__
    if typ == "tuple":
        if not isinstance(v, (list, tuple)) or not all(
                isinstance(e, (int, float)) and not isinstance(e, bool) for e in v):
            raise SemkpError(f"synthetic config: {key} must be a list of numbers, got {v!r}")
        return tuple(float(e) for e in v)
    if typ == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise SemkpError(f"synthetic config: {key} must be an integer, got {v!r}")
        return int(v)
    if typ == "float":
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise SemkpError(f"synthetic config: {key} must be a number, got {v!r}")
        return float(v)
    if typ == "str":
        if not isinstance(v, str):
            raise SemkpError(f"synthetic config: {key} must be a string, got {v!r}")
        return v
    raise AssertionError(typ)


def _section(cls, m: Any, where: str):
    if not isinstance(m, Mapping):
        raise SemkpError(f"synthetic config: {where} must be a mapping, got {type(m).__name__}")
    names = [f.name for f in fields(cls)]
    unknown = sorted(set(m) - set(names))
    if unknown:
        raise SemkpError(f"synthetic config: unknown key {where}.{unknown[0]}")
    missing = [f.name for f in fields(cls) if f.name not in m
               and f.default is dataclasses.MISSING]
    if missing:
        raise SemkpError(f"synthetic config: missing key {where}.{missing[0]}")
    return cls(**{f.name: _value(m[f.name], f.type, f"{where}.{f.name}") for f in fields(cls)
                  if f.name in m})


def _cameras(m: Any) -> dict:
    from semkp.cameras import CameraLayout
    try:
        layout = CameraLayout.from_config(m)
    except SemkpError as e:
        raise SemkpError(f"synthetic config: cameras: {e.problem}") from None
    return {k: list(v) for k, v in layout.rows.items()}


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise SemkpError(f"synthetic config: {message}")


def parse_config(cfg: Any) -> GeneratorConfig:
    """Validate a generator config (mapping or Hydra node) -> GeneratorConfig.

    Raises SemkpError naming the key on unknown/missing keys, bad types or values."""
    if isinstance(cfg, GeneratorConfig):
        return cfg
    m = _as_containers(cfg)
    if not isinstance(m, Mapping):
        raise SemkpError(f"synthetic config: expected a mapping, got {type(m).__name__}")
    top = {"version", "seed", "n_points", "cohorts", "animal", "posture", "rig", "cameras",
           "collection", "sensor", "filter", "preprocess"}
    unknown = sorted(set(m) - top)
    if unknown:
        raise SemkpError(f"synthetic config: unknown key {unknown[0]}")
    missing = sorted(top - set(m))
    if missing:
        raise SemkpError(f"synthetic config: missing key {missing[0]}")
    cohorts = m["cohorts"]
    _check(isinstance(cohorts, Mapping) and len(cohorts) > 0,
           f"cohorts must map cohort names to animal counts, got {cohorts!r}")
    for name, count in cohorts.items():
        _check(isinstance(name, str) and name.isidentifier(),
               f"cohort name {name!r} must be a plain identifier (it names a folder)")
        _check(isinstance(count, int) and not isinstance(count, bool) and count >= 0,
               f"cohorts.{name} must be a non-negative integer, got {count!r}")
    g = GeneratorConfig(
        version=_value(m["version"], "int", "version"),
        seed=_value(m["seed"], "int", "seed"),
        n_points=_value(m["n_points"], "int", "n_points"),
        cohorts=tuple((str(k), int(v)) for k, v in cohorts.items()),
        animal=_section(AnimalRanges, m["animal"], "animal"),
        posture=_section(PostureRanges, m["posture"], "posture"),
        rig=_section(RigConfig, m["rig"], "rig"),
        cameras=_cameras(m["cameras"]),
        collection=_section(CollectionConfig, m["collection"], "collection"),
        sensor=_section(SensorConfig, m["sensor"], "sensor"),
        filter=_section(FilterConfig, m["filter"], "filter"),
        preprocess=_section(PreprocessConfig, m["preprocess"], "preprocess"),
    )
    _validate(g)
    return g


def _validate(g: GeneratorConfig) -> None:
    _check(g.n_points >= 16, f"n_points must be at least 16, got {g.n_points}")
    a = g.animal
    for f in fields(AnimalRanges):
        v = getattr(a, f.name)
        if isinstance(v, tuple) and f.name not in ("hump_height", "belly_sag"):
            _check(len(v) == 3 and 0 < v[1] <= v[0] <= v[2],
                   f"animal.{f.name} must be [mean, low, high] with 0 < low <= mean <= high")
    _check(len(a.hump_height) == 2 and 0 <= a.hump_height[0] <= a.hump_height[1],
           "animal.hump_height must be [low, high]")
    _check(len(a.belly_sag) == 3 and 0 <= a.belly_sag[1] <= a.belly_sag[0] <= a.belly_sag[2],
           "animal.belly_sag must be [mean, low, high] with 0 <= low <= mean <= high")
    for p in ("size_correlation", "hump_probability", "tail_probability"):
        _check(0 <= getattr(a, p) <= 1, f"animal.{p} must be in [0, 1]")
    _check(a.spread > 0 and a.clip_margin >= 0,
           "animal.spread must be > 0 and animal.clip_margin >= 0")
    _check(0.0 <= a.neck_base_arc <= 0.45,
           "animal.neck_base_arc must be in [0, 0.45] m (0: the neck pivots about its root)")
    for f in fields(PostureRanges):
        if not f.name.endswith("_center"):
            _check(getattr(g.posture, f.name) >= 0, f"posture.{f.name} must be >= 0")
    _check(0.0 <= g.posture.gait_coupling <= 1.0, "posture.gait_coupling must be in [0, 1]")
    r, s, fl = g.rig, g.sensor, g.filter
    _check(r.race_width > 0.3, "rig.race_width must exceed 0.3 m")
    _check(r.side_x > r.race_width / 2, "rig.side_x must place the cameras outside the race")
    _check(r.top_z > r.floor_z + 1.0, "rig.top_z must be at least 1 m above rig.floor_z")
    _check(len(r.box_y) == 2 and r.box_y[0] < r.box_y[1], "rig.box_y must be [low, high]")
    _check(r.depth_clamp_margin >= 0, "rig.depth_clamp_margin must be >= 0")
    c = g.collection
    _check(c.scans_per_collection >= 0 and c.kick_onset >= 0,
           "collection.scans_per_collection and kick_onset must be >= 0")
    for f in fields(CollectionConfig):
        _check(getattr(c, f.name) >= 0, f"collection.{f.name} must be >= 0")
    _check(c.kick_probability <= 1 and c.missing_frame_max < 1,
           "collection.kick_probability must be <= 1 and missing_frame_max < 1")
    _check(16 <= s.width <= 4096 and 16 <= s.height <= 4096,
           f"sensor.width/height must be 16..4096 px, got {s.width} x {s.height}")
    _check(s.focal_848 > 0 and s.noise_focal_px > 0 and s.baseline > 0,
           "sensor focal lengths and baseline must be > 0")
    _check(0 < s.min_range < s.max_range, "sensor.min_range must be in (0, max_range)")
    _check(len(s.grazing) == 2 and 0 < s.grazing[0] < s.grazing[1] <= 90,
           "sensor.grazing must be [start, end] degrees with 0 < start < end <= 90")
    for p in ("patch_fraction", "pixel_dropout_side", "pixel_dropout_top",
              "flying_probability", "missing_frame_probability"):
        _check(0 <= getattr(s, p) < 1, f"sensor.{p} must be in [0, 1)")
    _check(s.patch_cell >= 1, "sensor.patch_cell must be >= 1")
    _check(fl.max_points >= g.n_points,
           f"filter.max_points ({fl.max_points}) must be >= n_points ({g.n_points})")
    _check(fl.ror_radius > 0 and fl.ror_min_neighbors >= 0, "filter.ror_* must be positive")
    _check(fl.sor_k >= 1 and fl.sor_std_ratio > 0, "filter.sor_k >= 1 and sor_std_ratio > 0")
    _check(fl.max_keypoint_gap > 0, "filter.max_keypoint_gap must be > 0")
    _check(g.preprocess.target_form in ("reference", "paper"),
           "preprocess.target_form must be 'reference' or 'paper'")


def load_preset(name: str = "default", overrides: list[str] | None = None) -> GeneratorConfig:
    """Compose conf/synthetic/<name>.yaml with Hydra (so `defaults:` lists work) and
    parse it; `overrides` are Hydra override strings relative to the preset, e.g.
    ["n_points=4096", "cohorts={a: 2}"]."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if not (CONF_DIR / "synthetic" / f"{name}.yaml").is_file():
        raise SemkpError(f"no synthetic preset '{name}'", CONF_DIR / "synthetic")
    was = GlobalHydra.instance().is_initialized()
    if was:  # compose in our own context; the caller's is restored after
        saved = GlobalHydra.instance().hydra
        GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = compose(config_name=f"synthetic/{name}",
                          overrides=[f"synthetic.{o}" if not o.startswith("synthetic.") else o
                                     for o in (overrides or [])])
    finally:
        if was:
            GlobalHydra.instance().initialize(saved)
    return parse_config(cfg.synthetic)
