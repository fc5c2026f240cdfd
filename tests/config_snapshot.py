"""The composed config of every run a user starts, as plain values, for before/after diffs.

A config refactor must not change what runs. `snapshot()` composes `make train`, the
README's commands and every job of every experiment (each sweep expanded to its jobs),
resolves every value it can (the `hydra:` resolver cannot run outside a Hydra app; such
leaves keep their text), drops the `hydra` node except the sweep's parameters, and
returns {run name: nested dict} (the paper preset's sweeps only as their first
composition: their jobs differ from cpu_sweep's only in the preset, covered by RUNS). tests/test_config_layout.py compares it with the
committed `tests/data/composed_configs.json`.

    python tests/config_snapshot.py            # rewrite the committed snapshot (after a
                                               # deliberate change; say why in the commit)
"""
from __future__ import annotations

import itertools
import json
import sys
from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, ListConfig, OmegaConf

import semkp  # noqa: F401  (registers the resolvers the configs use)

REPO = Path(__file__).resolve().parent.parent
SNAPSHOT = REPO / "tests" / "data" / "composed_configs.json"

#: name -> command-line overrides of `python -m semkp.train`
RUNS: dict[str, list[str]] = {
    "make_train": [],
    "kpconv": ["backbone=kpconv"],                  # its recipe: aug=all_occlusion, peak blend
    "kpconv_all": ["backbone=kpconv", "aug=all"],
    "paper_pointnet2": ["preset=paper"],
    "paper_kpconv": ["preset=paper", "backbone=kpconv"],
    "cpu_sweep_kpconv": ["preset=cpu_sweep", "backbone=kpconv"],
    "folder": ["data=folder", "data.source.root=/data/rig"],
    "gpu": ["trainer=gpu"],
    "ddp": ["trainer=ddp"],
}
#: experiments and the presets they are run with
EXPERIMENTS = {
    "ablation_aug": ["paper", "cpu_sweep"],
    "table_rmse": ["paper", "cpu_sweep"],
    "sampling_study": ["paper", "cpu_sweep"],
    "robustness": ["cpu_sweep"],
    "finetune_study": [None],
}


def _plain(node, cfg: DictConfig, key: str):
    """One node as plain values; an unresolvable leaf keeps its `${...}` text."""
    if isinstance(node, DictConfig):
        return {k: _plain(node._get_node(k), cfg, f"{key}.{k}" if key else str(k))
                for k in node.keys()}
    if isinstance(node, ListConfig):
        return [_plain(node._get_node(i), cfg, f"{key}[{i}]") for i in range(len(node))]
    try:
        return OmegaConf.to_container(OmegaConf.create({"v": node._dereference_node()._value()}))["v"]
    except Exception:  # noqa: BLE001 - e.g. ${hydra:runtime.cwd}
        return str(node._value())


def _jobs(params: dict) -> list[list[str]]:
    keys = list(params)
    values = [str(params[k]).split(",") for k in keys]
    return [[f"{k}={v}" for k, v in zip(keys, combo)] for combo in itertools.product(*values)]


def snapshot() -> dict:
    out: dict = {}
    conf = str(REPO / "conf")
    with initialize_config_dir(config_dir=conf, version_base="1.3"):
        def one(name, over):
            cfg = compose("train", overrides=over, return_hydra_config=True)
            sp = cfg.hydra.sweeper.params
            params = OmegaConf.to_container(sp, resolve=True) if sp else {}
            choices = OmegaConf.to_container(cfg.hydra.runtime.choices, resolve=True)
            body = {k: _plain(cfg._get_node(k), cfg, k) for k in cfg.keys() if k != "hydra"}
            body["_sweep_params"] = params
            body["_choices"] = {k: v for k, v in choices.items() if not k.startswith("hydra/")}
            out[name] = body
            return params

        for name, over in RUNS.items():
            one(name, over)
        for exp, presets in EXPERIMENTS.items():
            for preset in presets:
                base = [f"experiment={exp}"] + ([f"preset={preset}"] if preset else [])
                tag = f"{exp}@{preset}" if preset else exp
                params = one(tag, base)
                for job in (_jobs(params) if preset != "paper" else []):  # paper: covered by RUNS
                    one(f"{tag}/{' '.join(job)}", base + job)
            one(f"{exp}@seeds3", [f"experiment={exp}", "seeds=3"]) if exp != "finetune_study" else None
    return out


if __name__ == "__main__":
    SNAPSHOT.parent.mkdir(parents=True, exist_ok=True)
    snap = snapshot()
    SNAPSHOT.write_text(json.dumps(snap, indent=0, sort_keys=True) + "\n")
    print(f"{len(snap)} composed runs -> {SNAPSHOT}", file=sys.stderr)
