"""Start a training run from another model's weights: `init_from=CKPT|pretrained`, `freeze=`.

    python -m semkp.train init_from=pretrained data=folder data.source.root=ROOT
    python -m semkp.train init_from=RUN/checkpoints/epoch_039.ckpt freeze=encoder

init_from takes the network weights only (and the BatchNorm statistics, which are part
of them): the optimiser, the learning-rate schedule, the epoch and step counters, the
best validation error and the random states all start fresh, as in a run from random
weights; the data, augmentation and optimiser are this run's config. So it works
across data sources (a synthetic-trained model fine-tuned on `data=folder`).

The network must be the one the weights were trained in: `check_backbone` compares the
checkpoint's backbone config with this run's and refuses the first difference in one
line (a backbone's `WEIGHT_NEUTRAL_ARGS`, e.g. dropout or the search threads, may
differ). The keypoint schema may differ: with other keypoints (another number of them,
another animal, or other names) the encoder and decoder are loaded and the output layer
(the backbone's `OUTPUT_LAYER`, the only layer whose size is the number of keypoints)
keeps this run's fresh initialisation: a new head.

freeze= names parts of the backbone (its `parts()`: for PointNet++ and KPConv
`encoder`, `decoder`, `head`): their parameters get no gradient and are left out of
the optimiser, and their BatchNorm layers stay in eval mode (the running statistics of
the source data are kept; updating them from a handful of target scans while the
weights around them stay fixed would shift every feature).
"""
from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

from torch import nn

from semkp.errors import SemkpError
from semkp.scan import KeypointSchema

log = logging.getLogger("semkp.train")


@dataclass
class InitReport:
    """What `init_network` did (plain values; stored in the checkpoint meta `init_from`)."""
    checkpoint: str
    pretrained: bool
    loaded: list[str] = field(default_factory=list)   # state-dict keys taken from the checkpoint
    new_head: str | None = None                        # why the output layer is new, or None
    frozen: list[str] = field(default_factory=list)    # part names (freeze=)

    def as_meta(self) -> dict:
        return {"checkpoint": self.checkpoint, "pretrained": self.pretrained,
                "loaded_tensors": len(self.loaded), "new_head": self.new_head,
                "frozen": list(self.frozen)}


# ----------------------------------------------------------------------------- backbone
def _class_of(target: str):
    from hydra.utils import get_class
    try:
        return get_class(str(target))
    except Exception as e:
        raise SemkpError(f"backbone _target_ {target!r} cannot be imported ({type(e).__name__})") from None


def _effective(cfg: Mapping, cls) -> dict:
    """The constructor arguments a backbone config gives, with conf/backbone/'s values for
    those it leaves out (a checkpoint from an older semkp may lack a newer argument)."""
    from semkp.models import complete_backbone_config
    full = complete_backbone_config(cfg)
    return _tuples_as_lists({k: v for k, v in full.items() if not str(k).startswith("_")})


def _tuples_as_lists(x):
    """Tuples as lists: config values from YAML, a checkpoint's meta and a signature's
    defaults compare alike (numbers: `_same`)."""
    if isinstance(x, dict):
        return {k: _tuples_as_lists(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_tuples_as_lists(v) for v in x]
    return x


def _same(a, b) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return float(a) == float(b)
    return a == b


def _override_text(v) -> str:
    """A value as a Hydra command-line override writes it."""
    if isinstance(v, (list, dict)):
        return json.dumps(v, separators=(",", ":"))
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def check_backbone(source: Mapping, current: Mapping, path: str | Path) -> None:
    """Refuse (SemkpError, one line naming `path` and the first differing key) a backbone
    config `current` whose weights are not those of `source` (the checkpoint's meta)."""
    src_cls, cur_cls = _class_of(source.get("_target_")), _class_of(current.get("_target_"))
    if src_cls is not cur_cls:
        raise SemkpError(f"init_from: the checkpoint is a {src_cls.__name__} "
                         f"(backbone._target_={source.get('_target_')}), this run builds a "
                         f"{cur_cls.__name__}; pick the checkpoint's backbone", path)
    neutral = set(getattr(cur_cls, "WEIGHT_NEUTRAL_ARGS", ("out_channels",)))
    src, cur = _effective(source, src_cls), _effective(current, cur_cls)
    differ = [k for k in sorted(set(src) | set(cur))
              if k not in neutral and not _same(src.get(k), cur.get(k))]
    if not differ:
        return
    k = differ[0]
    more = f" (also {', '.join('backbone.' + d for d in differ[1:])})" if len(differ) > 1 else ""
    raise SemkpError(f"init_from: backbone.{k} is {_override_text(src.get(k))} in the checkpoint "
                     f"but {_override_text(cur.get(k))} in this run{more}; the weights fit only "
                     f"their own network: set backbone.{k}={_override_text(src.get(k))}", path)


def _parts(net: nn.Module) -> dict[str, list[nn.Module]]:
    parts = getattr(net, "parts", None)
    if parts is None:
        raise SemkpError(f"freeze: the backbone {type(net).__name__} names no parts "
                         "(define parts() in its module)")
    return parts()


def parts_to_freeze(net: nn.Module, names: Iterable[str]) -> list[nn.Module]:
    """The modules of the named parts of `net` (its `parts()`); SemkpError on an unknown
    part. semkp.module.KeypointModule.freeze_parts does the freezing (see the module docstring)."""
    parts = _parts(net)
    modules = []
    for name in names:
        if name not in parts:
            raise SemkpError(f"freeze={name}: {type(net).__name__} has the parts "
                             f"{', '.join(parts)} (several: freeze=[encoder,decoder])")
        modules += parts[name]
    return modules


def parse_freeze(value) -> list[str]:
    """freeze= as a list of part names: null, 'encoder', 'encoder,decoder' or a list."""
    if value in (None, "", "null", "none"):
        return []
    if isinstance(value, str):
        return [v.strip() for v in value.split(",") if v.strip()]
    return [str(v) for v in value]


# ----------------------------------------------------------------------------- weights
def init_network(net: nn.Module, backbone_cfg: Mapping, schema: KeypointSchema,
                 init_from: str | Path, target: Mapping | None = None) -> InitReport:
    """Load the network weights of checkpoint `init_from` (a Lightning checkpoint of
    semkp.train, a bundled-weights file, or `pretrained`) into `net`, built from
    `backbone_cfg` for `schema`. With another keypoint schema the output layer keeps
    its fresh initialisation. SemkpError (one line naming the file) when the weights do
    not fit. `target` (this run's heat target) only adds a warning when it is not the
    checkpoint's."""
    from semkp import pretrained
    from semkp.inference import read_checkpoint, resolve_checkpoint
    path = resolve_checkpoint(init_from)
    ckpt = read_checkpoint(path)
    meta = ckpt["hyper_parameters"]["meta"]
    check_backbone(meta["backbone"], backbone_cfg, path)
    try:
        source_schema = KeypointSchema.from_config(meta["keypoints"])
    except SemkpError as e:
        raise SemkpError(f"init_from: checkpoint meta: {e}", path) from None
    weights = {k[len("net."):]: v for k, v in ckpt["state_dict"].items() if k.startswith("net.")}
    if not weights:
        raise SemkpError("init_from: checkpoint state_dict has no 'net.' weights", path)
    # Same schema: every weight is loaded, the output layer too. Another schema: the
    # output layer's rows are other keypoints (or another number of them), so it keeps
    # the fresh initialisation the network was just built with (seeded by the run).
    report = InitReport(checkpoint=str(path), pretrained=pretrained.is_bundled(path))
    layer = None  # the output layer, when it starts anew
    if source_schema != schema:
        layer = getattr(net, "OUTPUT_LAYER", None)
        if layer is None:
            raise SemkpError(f"init_from: the checkpoint's keypoints differ from this run's and "
                             f"{type(net).__name__} names no OUTPUT_LAYER to start anew", path)
        why = (f"{source_schema.m} -> {schema.m} keypoints" if source_schema.m != schema.m else
               f"keypoints {list(source_schema.names)} -> {list(schema.names)}")
        weights = {k: v for k, v in weights.items() if not k.startswith(layer + ".")}
        report.new_head = f"{layer} ({why})"
    own = net.state_dict()
    for k, v in weights.items():
        if k not in own:
            raise SemkpError(f"init_from: weight {k} of the checkpoint is not in this run's "
                             f"{type(net).__name__}", path)
        if tuple(v.shape) != tuple(own[k].shape):
            raise SemkpError(f"init_from: weight {k} is {tuple(v.shape)} in the checkpoint but "
                             f"{tuple(own[k].shape)} in this run's {type(net).__name__}", path)
    missing = sorted(set(own) - set(weights))
    unexplained = [k for k in missing if not (layer and k.startswith(layer + "."))]
    if unexplained:
        raise SemkpError(f"init_from: the checkpoint lacks weight {unexplained[0]} of this run's "
                         f"{type(net).__name__}", path)
    net.load_state_dict(weights, strict=False)  # every key and shape checked above
    report.loaded = sorted(weights)
    log.info("init_from: %d weight tensors (%d values) from %s%s", len(weights),
             sum(v.numel() for v in weights.values()), path,
             " (the bundled pretrained model)" if report.pretrained else "")
    if report.new_head:
        log.info("init_from: new output layer %s, freshly initialised; the rest of the "
                 "network is the checkpoint's", report.new_head)
    else:
        log.info("init_from: the checkpoint's keypoints are this run's (%s): its output "
                 "layer is loaded too", ", ".join(schema.names))
    if target is not None and dict(meta.get("target") or {}) not in ({}, dict(target)):
        log.warning("init_from: the checkpoint was trained on the heat target %s, this run "
                    "uses %s", dict(meta.get("target")), dict(target))
    return report
