"""Point-cloud backbones: (B, n, 3) points -> (B, n, m) per-point heat (docs/CONTRACTS.md).

A backbone's arguments are all required; their values live in conf/backbone/<name>.yaml
and conf/preset_backbone/<preset>_<name>.yaml. `build_backbone` reads those two files
(what `python -m semkp.train backbone=NAME preset=PRESET` composes) for code outside
Hydra: tests, benchmarks, notebooks.
"""
from __future__ import annotations

from pathlib import Path

from .kpconv import KPConvNet
from .kpconv_ops import KPConvNeighbourhoods
from .pointnet2 import PointNet2, PointNet2Neighbourhoods

__all__ = ["KPConvNet", "KPConvNeighbourhoods", "PointNet2", "PointNet2Neighbourhoods",
           "backbone_config", "build_backbone", "complete_backbone_config"]


def _load_group_file(path: Path):
    """One group file merged over the files of its own defaults list (same group)."""
    from omegaconf import OmegaConf
    node = OmegaConf.load(path)
    parts = []
    for item in node.pop("defaults", []) or []:
        if isinstance(item, str) and item != "_self_":
            parts.append(_load_group_file(path.parent / f"{item}.yaml"))
    return OmegaConf.merge(*parts, node) if parts else node


def backbone_config(name: str, preset: str = "cpu") -> dict:
    """The backbone config `backbone=name preset=preset` composes, as a plain dict."""
    from omegaconf import OmegaConf
    from semkp.cli import CONF_DIR
    conf = Path(CONF_DIR)
    base, sizes = conf / "backbone" / f"{name}.yaml", conf / "preset_backbone" / f"{preset}_{name}.yaml"
    for path in (base, sizes):
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such backbone / preset file")
    return OmegaConf.to_container(OmegaConf.merge(_load_group_file(base), _load_group_file(sizes)),
                                  resolve=True)


def build_backbone(name: str, preset: str = "cpu", **overrides):
    """The network of `backbone_config(name, preset)` with `overrides` (constructor
    arguments) applied, e.g. build_backbone("pointnet2", out_channels=2, width=0.25)."""
    from hydra.utils import get_class
    cfg = {**backbone_config(name, preset), **overrides}
    return get_class(cfg.pop("_target_"))(**cfg)  # a bad value raises the class's own error


#: Arguments renamed since checkpoints were first written: _target_ -> {old: new}.
RENAMED = {"semkp.models.PointNet2": {"activation": "output_activation"}}


def complete_backbone_config(cfg) -> dict:
    """A saved backbone config (a checkpoint's meta) in today's terms: renamed arguments
    (RENAMED) under their new names, and the keys it lacks taken from the conf/backbone/
    file of the same `_target_` (a checkpoint written before a backbone gained an
    argument still loads, with that argument at the file's value)."""
    from omegaconf import OmegaConf
    from semkp.cli import CONF_DIR
    given = OmegaConf.to_container(cfg, resolve=True) if OmegaConf.is_config(cfg) else dict(cfg)
    for old, new in RENAMED.get(given.get("_target_"), {}).items():
        if old in given and new not in given:
            given[new] = given.pop(old)
    for path in sorted((Path(CONF_DIR) / "backbone").glob("*.yaml")):
        base = OmegaConf.to_container(_load_group_file(path), resolve=True)
        if base.get("_target_") == given.get("_target_"):
            return {**base, **given}
    return given
