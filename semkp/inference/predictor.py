"""Checkpoint loading and the predictor: what every command that runs a trained model needs.

predict, evaluate, robustness and annotate (and train's `init_from`) load models here:
- `resolve_checkpoint`: a `ckpt=` value (a path, or `pretrained` for the bundled model);
- `read_checkpoint`: the checkpoint dict, checked to be semkp's, safely (weights_only);
- `load_model` -> `Predictor`: the backbone rebuilt from the checkpoint's meta alone (no
  training config), with the keypoint schema, its keypoint shape decoder if it has one, the point count it was trained on and the
  fewest points it accepts (the backbone's own `min_points`);
- `input_rows`: which rows of a scan the model sees (preprocess's seeded subset);
- `low_confidence_of`: the low-confidence threshold (override, calibrated, or 0.6).
"""
from __future__ import annotations

import pickle
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from semkp.errors import SemkpError
from semkp.inference.keypoints import DEFAULT_RADIUS, confidence, extract_keypoints, peak_index, resolve_method
from semkp.scan import KeypointSchema

#: Points per scan assumed when a checkpoint's meta does not say (preprocess's default).
DEFAULT_N_POINTS = 20000
#: Between the paper's peak heat of a well seen (0.79) and a poorly seen (0.45) keypoint:
#: the threshold of a checkpoint that carries no calibrated one (meta `low_confidence`).
DEFAULT_LOW_CONFIDENCE = 0.6
#: Fewest points any backbone can take (PointNet++ interpolates from 3 neighbours).
NET_MIN_POINTS = 3


# ----------------------------------------------------------------------------- model
def resolve_checkpoint(ckpt: str | Path) -> Path:
    """What a `ckpt=` (or `init_from=`) value names: a path, or `pretrained` for the model
    bundled with semkp (`semkp.pretrained.path()`; SemkpError when this installation has
    none). The one place the name is resolved: predict, evaluate, robustness, annotate
    and train's init_from all come through here (read_checkpoint calls it)."""
    if str(ckpt) != "pretrained":
        return Path(ckpt).expanduser()
    try:
        from semkp import pretrained
    except ModuleNotFoundError as e:
        if e.name not in ("semkp.pretrained", "semkp"):
            raise  # the bundle exists but something it needs is missing: a real error
        raise SemkpError("ckpt=pretrained: no bundled model in this installation; "
                         "pass ckpt=PATH") from None
    return Path(pretrained.path())


def _bundle_as_checkpoint(ckpt: dict, path: Path) -> dict:
    """A bundled-weights file (semkp.pretrained's format) in the layout of a Lightning
    checkpoint of semkp.train: `state_dict` with the `net.` prefix and
    `hyper_parameters.meta`, so every reader of checkpoints takes either."""
    from semkp.pretrained import FORMAT_VERSION
    if ckpt.get("format_version") != FORMAT_VERSION:
        raise SemkpError(f"bundled-weights file of format version {ckpt.get('format_version')!r}; "
                         f"this semkp reads version {FORMAT_VERSION}", path)
    weights, meta = ckpt.get("state_dict"), ckpt.get("meta")
    if not isinstance(weights, dict) or not isinstance(meta, dict):
        raise SemkpError("bundled-weights file without a state_dict and meta", path)
    return {"state_dict": {f"net.{k}": v for k, v in weights.items()},
            "hyper_parameters": {"meta": meta}, "semkp_bundle": True}


def read_checkpoint(path: str | Path, map_location="cpu") -> dict:
    """The checkpoint's dict, checked to be a semkp one (SemkpError naming the file).

    Takes a Lightning checkpoint of semkp.train or a bundled-weights file
    (semkp.pretrained; returned in the Lightning layout, with `semkp_bundle: True`),
    and the name `pretrained` (resolve_checkpoint).
    torch.load with weights_only=True: semkp checkpoints hold plain values only (tensors,
    numbers, strings, dicts), so nothing in the file can run code while it loads.
    """
    path = resolve_checkpoint(path)
    if not path.is_file():
        raise SemkpError("checkpoint not found", path)
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as e:
        text = str(e)
        if "can still be loaded" not in text:  # not a torch file at all
            raise SemkpError("not a readable PyTorch checkpoint", path) from None
        found = re.search(r"GLOBAL (\S+) was not an allowed global", text)
        what = f" ({found.group(1)})" if found else ""
        raise SemkpError(f"checkpoint holds a pickled object{what} that safe loading "
                         "(weights_only) refuses: not a checkpoint of semkp.train", path) from None
    except Exception as e:  # not a zip / pickle, truncated, a class that no longer exists
        raise SemkpError(f"not a readable PyTorch checkpoint ({type(e).__name__}: "
                         f"{str(e).splitlines()[0] if str(e) else ''})", path) from None
    if isinstance(ckpt, dict) and ckpt.get("format") == "semkp-weights":
        ckpt = _bundle_as_checkpoint(ckpt, path)
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt:
        raise SemkpError("not a Lightning checkpoint (no state_dict)", path)
    meta = (ckpt.get("hyper_parameters") or {}).get("meta")
    if not isinstance(meta, dict) or not meta.get("backbone") or not meta.get("keypoints"):
        raise SemkpError("not a semkp checkpoint: hyper_parameters has no meta with the "
                         "backbone and keypoint schema (save it with semkp.train)", path)
    return ckpt


#: Why a bundled-weights file is not rewritten (update_checkpoint_meta's default).
BUNDLE_NOT_REWRITTEN = ("a bundled-weights file is not rewritten in place; re-export it "
                        "(python -m semkp.pretrained.export)")


def update_checkpoint_meta(path: str | Path, updates: dict, remove: tuple = (),
                           bundle_problem: str = BUNDLE_NOT_REWRITTEN) -> None:
    """Set `updates` (plain values) in a checkpoint's hyper_parameters.meta and drop the
    keys `remove`, atomically; the rest of the file is unchanged. A bundled-weights file
    is not rewritten in place (SemkpError `bundle_problem` naming it)."""
    from semkp.io import atomic_path
    path = resolve_checkpoint(path)
    ckpt = read_checkpoint(path)
    if ckpt.get("semkp_bundle"):
        raise SemkpError(bundle_problem, path)
    meta = ckpt["hyper_parameters"]["meta"]
    for key in remove:
        meta.pop(key, None)
    meta.update(updates)
    with atomic_path(path) as tmp:
        torch.save(ckpt, tmp)


def low_confidence_of(meta: dict | None, override: float | None = None) -> tuple[float, str]:
    """(threshold, where it came from): `override` when given ("override"), else the
    checkpoint meta's calibrated `low_confidence` ("checkpoint"), else 0.6 ("default")."""
    if override is not None:
        value = float(override)
        if not 0.0 <= value <= 1.0:
            raise SemkpError(f"low_confidence={override}: expected a peak heat in [0, 1]")
        return value, "override"
    stored = (meta or {}).get("low_confidence")
    if isinstance(stored, (int, float)) and not isinstance(stored, bool) and 0.0 <= stored <= 1.0:
        return float(stored), "checkpoint"
    return DEFAULT_LOW_CONFIDENCE, "default"


@dataclass
class Predictor:
    """A trained backbone with what inference needs (see `load_model`)."""

    net: torch.nn.Module
    schema: KeypointSchema
    meta: dict
    device: torch.device
    n_points: int
    min_points: int
    path: Path | None = None
    decoder: object | None = None  # semkp.shape.ShapeDecoder of the meta, or None
    mirror: bool = True  # heats averaged with the mirrored scan's (semkp.models.mirror)

    @torch.inference_mode()
    def heat(self, points: torch.Tensor) -> torch.Tensor:
        """points (B, n, 3) on self.device -> heat (B, n, m): the network's, averaged with
        the mirrored scan's unless `mirror` is off (semkp.models.mirror.network_heat)."""
        from semkp.models.mirror import network_heat
        return network_heat(self.net, points, None, self.schema.flip_permutation, self.mirror)

    @property
    def shape_refine(self) -> float | None:
        """The joint refinement's variance (m^2) the decoder runs with; None without one."""
        return self.decoder.settings.shape_refine if self.decoder is not None else None

    @property
    def heat_fit(self) -> float | None:
        """The heat fit's radius (m, 0: off) the decoder runs with; None without one."""
        return self.decoder.settings.heat_fit if self.decoder is not None else None

    @property
    def heat_fit_peak(self) -> str | None:
        """How the heat fit reads the heats ("local", "free", "hole": semkp.shape.heat_fit)
        where it runs; None without a decoder or with the fit off."""
        if self.decoder is None or not self.decoder.settings.heat_fit > 0:
            return None
        return self.decoder.settings.heat_fit_peak

    @property
    def heat_fit_share(self) -> float | None:
        """The free fit's share of each keypoint where the heat fit runs with the peak
        "blend"; None otherwise."""
        if self.heat_fit_peak != "blend":
            return None
        return float(self.decoder.settings.heat_fit_share)

    def set_shape_refine(self, value) -> None:
        """A command's `shape_refine=` (m^2, the shape decoder's joint refinement,
        semkp.shape.DecoderSettings) over the checkpoint's stored value; None keeps it.
        SemkpError (naming the checkpoint) without a shape decoder or for a negative value."""
        self._set_decoder_setting("shape_refine", value, "a variance in m^2 (>= 0)")

    def set_heat_fit(self, value) -> None:
        """A command's `heat_fit=` (m, the shape decoder's heat fit radius, 0: off) over
        the checkpoint's stored value; None keeps it. SemkpError as set_shape_refine."""
        self._set_decoder_setting("heat_fit", value, "a radius in metres (>= 0; 0: off)")

    def set_missing_cameras(self, value) -> None:
        """A command's `missing_cameras=` (true / false: the shape decoder's missing-camera
        reading, docs/shape.md) over the checkpoint's; None keeps it. SemkpError (naming the
        checkpoint) without a shape decoder or for a value that is not true or false."""
        from semkp.cli import parse_bool
        self._set_decoder_setting("missing_cameras", value, "true or false", parse_bool)

    def set_decoder_overrides(self, shape_refine=None, heat_fit=None, missing_cameras=None) -> None:
        """A command's shape-decoder overrides at once (set_shape_refine, set_heat_fit,
        set_missing_cameras); None keeps the checkpoint's value."""
        self.set_shape_refine(shape_refine)
        self.set_heat_fit(heat_fit)
        self.set_missing_cameras(missing_cameras)

    def _set_decoder_setting(self, name: str, value, expected: str, parse=float) -> None:
        if value in (None, "", "null"):
            return
        from dataclasses import replace
        from semkp.shape import ShapeDecoder
        if self.decoder is None:
            raise SemkpError(f"{name}={value}: the checkpoint has no shape decoder "
                             "(python -m semkp.shape fits one)", self.path)
        try:
            parsed = parse(value)
        except (TypeError, ValueError):
            raise SemkpError(f"{name}={value}: expected {expected}") from None
        self.decoder = ShapeDecoder(self.decoder.model,
                                    replace(self.decoder.settings, **{name: parsed}).check())

    @property
    def missing_cameras(self) -> bool | None:
        """Whether the decoder reads missing cameras: True (its table stored and on),
        False (stored, switched off), None (no decoder or no table)."""
        if self.decoder is None or self.decoder.settings.camera_ids is None:
            return None
        return bool(self.decoder.settings.missing_cameras)

    def method_of(self, method: str) -> str:
        """A `method=` value -> the extraction used (`auto`: shape if this checkpoint
        carries a shape model, else refined; semkp.inference.keypoints.resolve_method)."""
        return resolve_method(method, self.decoder)

    @torch.inference_mode()
    def keypoints_of(self, heat: torch.Tensor, points: torch.Tensor, method: str = "auto",
                     radius: float = DEFAULT_RADIUS, camera: np.ndarray | None = None) -> dict:
        """heat (1, n, m), points (1, n, 3) -> dict: keypoints (m, 3), method (the one
        used), plausibility (the configuration's energy under the shape decoder,
        semkp.shape.decode: -log heat + weight * d2 / 2, higher is less plausible; None
        without a shape model), shape_d2 (its d2 under the shape model alone; None
        without one) and placed (m,) bool (keypoints placed from the others by the
        shape decoder). camera (n,): each point's camera id; the shape decoder reads the
        rig's missing cameras from it (docs/shape.md), and missing_cameras lists them
        (None: not read, no camera table or no ids; always None for argmax and refined)."""
        method = self.method_of(method)
        m = heat.shape[-1]
        if method == "shape":
            cam = None if camera is None else np.asarray(camera).reshape(1, -1)
            d = self.decoder.decode(heat, points, radius, cam)[0]
            return {"keypoints": d.keypoints.astype(np.float32), "method": method,
                    "plausibility": float(d.energy), "shape_d2": float(d.d2),
                    "placed": d.placed.copy(),
                    "missing_cameras": d.missing_cameras}
        kp = extract_keypoints(heat, points, method, radius)[0].float().cpu().numpy()
        energy = d2 = None
        if self.decoder is not None:
            energy, d2 = self.decoder.score(kp, confidence(heat)[0].double().cpu().numpy())
        return {"keypoints": kp, "method": method, "plausibility": energy, "shape_d2": d2,
                "placed": np.zeros(m, dtype=bool), "missing_cameras": None}

    @torch.inference_mode()
    def predict(self, points: np.ndarray, method: str = "auto",
                radius: float = DEFAULT_RADIUS, camera: np.ndarray | None = None) -> dict:
        """points (n, 3) -> dict: heat (n, m), confidence (m,), peak (m,), and
        keypoints_of's keypoints (m, 3), method, plausibility, placed, missing_cameras
        (camera (n,): each point's camera id, or None)."""
        x = torch.from_numpy(np.ascontiguousarray(points, dtype=np.float32))[None].to(self.device)
        h = self.heat(x)
        return {"heat": h[0].float().cpu().numpy(), **self.keypoints_of(h, x, method, radius, camera),
                "confidence": confidence(h)[0].cpu().numpy(),
                "peak": peak_index(h)[0].cpu().numpy()}


def resolve_device(device: str | None) -> torch.device:
    """'cpu' | 'cuda' | 'cuda:N' | 'auto' (cuda if available)."""
    device = str(device or "cpu")
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise SemkpError(f"device={device} but torch sees no CUDA device; use device=cpu")
    try:
        return torch.device(device)
    except RuntimeError as e:
        raise SemkpError(f"device={device}: {e}") from None


def load_model(ckpt_path: str | Path, device: str = "cpu",
               min_points: int | None = None, mirror: bool = True) -> Predictor:
    """Rebuild the backbone from a checkpoint's meta and load its `net.` weights.
    `ckpt_path`: a Lightning checkpoint, a bundled-weights file, or `pretrained`.
    `mirror`: heats averaged with the mirrored scan's (the default; False: the single
    pass, as every number before 2026-12-22's third session was measured).

    Nothing of the training config is needed. Raises SemkpError on a missing or foreign
    checkpoint, or weights that do not fit the backbone the meta describes.
    """
    from hydra.utils import instantiate

    path = resolve_checkpoint(ckpt_path)
    dev = resolve_device(device)
    ckpt = read_checkpoint(path, map_location=dev)  # straight onto the GPU with device=cuda
    meta = ckpt["hyper_parameters"]["meta"]
    try:
        schema = KeypointSchema.from_config(meta["keypoints"])
    except SemkpError as e:
        raise SemkpError(f"checkpoint meta: {e}", path) from None
    try:
        from semkp.models import complete_backbone_config
        net = instantiate(complete_backbone_config(meta["backbone"]), out_channels=schema.m)
    except Exception as e:
        raise SemkpError(f"cannot build the backbone of its meta ({type(e).__name__}: "
                         f"{str(e).splitlines()[0] if str(e) else ''})", path) from None
    weights = {k[len("net."):]: v for k, v in ckpt["state_dict"].items() if k.startswith("net.")}
    if not weights:
        raise SemkpError("checkpoint state_dict has no 'net.' weights", path)
    try:
        net.load_state_dict(weights, strict=True)
    except RuntimeError as e:
        first = str(e).splitlines()[0] + " " + (str(e).splitlines()[1].strip() if "\n" in str(e) else "")
        raise SemkpError(f"weights do not fit the backbone of its meta ({first[:200]})", path) from None
    net.eval().to(dev)
    n_points = int(meta.get("n_points") or DEFAULT_N_POINTS)
    if min_points is None:  # the backbone's own answer (PointNet++: its first FPS level)
        own = getattr(net, "min_points", None)
        min_points = own(n_points) if callable(own) else max(1, n_points // 10)
    # whatever is asked, a cloud needs NET_MIN_POINTS (PointNet++'s feature propagation
    # interpolates from 3 neighbours; fewer gave a bare ValueError deep in the network)
    decoder = None
    if meta.get("shape_decoder"):  # fitted by training (or python -m semkp.shape)
        from semkp.shape import ShapeDecoder
        try:
            decoder = ShapeDecoder.from_meta(meta["shape_decoder"])
        except SemkpError as e:
            raise SemkpError(str(e), path) from None
        if decoder.model.m != schema.m:
            raise SemkpError(f"checkpoint meta: shape model of {decoder.model.m} keypoints for "
                             f"a schema of {schema.m}", path)
    return Predictor(net=net, schema=schema, meta=meta, device=dev, n_points=n_points,
                     min_points=max(int(min_points), NET_MIN_POINTS), path=path, decoder=decoder,
                     mirror=bool(mirror))


# ----------------------------------------------------------------------------- inputs
def input_rows(n: int, name: str, n_points: int, min_points: int, seed: int = 0,
               path: Path | None = None) -> np.ndarray:
    """Rows of an n-point scan the model sees: a seeded subset of n_points as preprocess
    draws it when n > n_points, else all. SemkpError if n < min_points."""
    from semkp.preprocess import scan_seed, subset_indices
    if n < min_points:
        raise SemkpError(f"scan has {n} points, far fewer than the model's input "
                         f"({n_points} points; at least min_points={min_points} needed)", path)
    if n > n_points:
        return subset_indices(n, n_points, np.random.default_rng(scan_seed(seed, name)))
    return np.arange(n)


def model_line(predictor: Predictor) -> str:
    """Which model a command uses, in one line (the bundled one with its provenance)."""
    from semkp import pretrained
    if pretrained.is_bundled(predictor.path):
        return f"model: {pretrained.describe()}"
    return f"model: checkpoint {predictor.path}"


def parse_low_confidence(value) -> float | None:
    """A config value that may be null (None), else a number (SemkpError otherwise)."""
    if value in (None, "", "null"):
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        raise SemkpError(f"low_confidence={value!r}: expected a number in [0, 1] or null") from None


