"""What a config file says is what runs: the layout rules of conf/, checked.

- Every run a user starts composes to the committed snapshot (tests/config_snapshot.py):
  a refactor of conf/ that changes a value fails here with the keys that moved.
- No key is set by every preset (it would be a default nobody runs).
- Every preset x backbone has its preset_backbone file; a missing one fails at compose.
- `seeds=N` is any positive count; anything else stops the sweep before a job runs.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import HydraException
from omegaconf import OmegaConf

from tests.config_snapshot import SNAPSHOT, snapshot

REPO = Path(__file__).resolve().parent.parent
CONF = REPO / "conf"


def _diff(a, b, path=""):
    """Leaf paths where a and b differ (at most a handful, for the message)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}.{k}: {'missing before' if k not in a else 'missing now'}")
            else:
                out += _diff(a[k], b[k], f"{path}.{k}")
        return out
    return [] if a == b else [f"{path}: {a!r} -> {b!r}"]


def test_every_run_composes_to_the_committed_snapshot():
    before = json.loads(SNAPSHOT.read_text())
    now = json.loads(json.dumps(snapshot(), sort_keys=True))  # same JSON types as the file
    assert sorted(now) == sorted(before)
    changed = {name: _diff(before[name], now[name]) for name in before}
    changed = {k: v[:5] for k, v in changed.items() if v}
    assert not changed, ("composed configs changed (if deliberate: python tests/config_snapshot.py)\n"
                         + "\n".join(f"{k}: {v}" for k, v in list(changed.items())[:10]))


def _leaves(node, prefix=""):
    if isinstance(node, dict):
        for k, v in node.items():
            if k == "defaults":
                continue
            yield from _leaves(v, f"{prefix}.{k}" if prefix else k)
    else:
        yield prefix


def test_no_key_is_set_by_every_preset():
    import yaml
    presets = sorted((CONF / "preset").glob("*.yaml"))
    assert len(presets) >= 2
    # a preset that includes another (cpu_sweep: cpu) sets what it includes
    def keys(path):
        data = yaml.safe_load(path.read_text()) or {}
        own = set(_leaves(data))
        for d in data.get("defaults", []):
            if isinstance(d, str) and d != "_self_":
                own |= keys(path.parent / f"{d}.yaml")
            elif isinstance(d, dict):  # override /group: option counts as setting `group`
                own |= {k.split()[-1].lstrip("/") for k in d}
        return own
    everywhere = set.intersection(*(keys(p) for p in presets))
    assert not everywhere, f"set by every preset, so no group file's default ever runs: {sorted(everywhere)}"


def test_every_preset_backbone_combination_has_its_file():
    presets = [p.stem for p in (CONF / "preset").glob("*.yaml")]
    backbones = [p.stem for p in (CONF / "backbone").glob("*.yaml")]
    missing = [f"{p}_{b}" for p in presets for b in backbones
               if not (CONF / "preset_backbone" / f"{p}_{b}.yaml").is_file()]
    assert not missing


def test_kpconvs_recipe_trains_for_holes_and_the_papers_presets_keep_the_papers_aug():
    """backbone=kpconv under preset=cpu (make train's) is the twenty-second pre-registered
    test's recipe: aug=all_occlusion and the heat fits blended; aug= and
    model.shape_fit_peak= each override their half; PointNet++ and the paper's presets
    keep aug=all and the local peak."""
    def run(*overrides):
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            cfg = compose("train", overrides=list(overrides), return_hydra_config=True)
        return cfg.hydra.runtime.choices.aug, bool(cfg.aug.occlusion.enabled), cfg.model.shape_fit_peak
    assert run("backbone=kpconv") == ("all_occlusion", True, "blend")
    assert run("backbone=kpconv", "aug=all") == ("all", False, "blend")
    assert run("backbone=kpconv", "aug=none") == ("none", False, "blend")
    assert run("backbone=kpconv", "model.shape_fit_peak=local") == ("all_occlusion", True, "local")
    assert run() == ("all", False, "local")
    for preset in ("paper", "cpu_sweep"):
        assert run("backbone=kpconv", f"preset={preset}") == ("all", False, "local"), preset
        assert run(f"preset={preset}") == ("all", False, "local"), preset


def test_a_missing_preset_backbone_combination_fails_at_compose(tmp_path):
    # a new backbone without its preset files: compose must refuse, not train at full size
    extra = tmp_path / "conf"
    (extra / "backbone").mkdir(parents=True)
    (extra / "backbone" / "newnet.yaml").write_text("_target_: torch.nn.Identity\nout_channels: 6\n")
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        with pytest.raises(HydraException, match="preset_backbone"):
            compose("train", overrides=[f"hydra.searchpath=[file://{extra}]", "backbone=newnet"])


def test_seeds_n_is_any_positive_count_and_anything_else_stops_the_sweep():
    from omegaconf.errors import InterpolationResolutionError
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        for exp in ("ablation_aug", "finetune_study"):
            cfg = compose("train", overrides=[f"experiment={exp}", "seeds=4"], return_hydra_config=True)
            assert OmegaConf.to_container(cfg.hydra.sweeper.params, resolve=True)["seed"] == "1,2,3,4"
        for bad in ("0", "2.5", "three"):
            cfg = compose("train", overrides=["experiment=ablation_aug", f"seeds={bad}"],
                          return_hydra_config=True)
            with pytest.raises(InterpolationResolutionError, match=f"seeds={bad}: must be a positive integer"):
                OmegaConf.to_container(cfg.hydra.sweeper.params, resolve=True)


def test_sampling_study_equal_steps_gives_each_size_the_full_splits_steps():
    """The paper's rule by default (the same epochs at every size); equal_steps=true
    scales the epochs by reference_scans / n_train: 15 epochs over 247 scans are
    15 * 247 / 50 = 74.1 -> 74 epochs over 50 scans (the same 3705 scans seen)."""
    from omegaconf.errors import InterpolationResolutionError
    from semkp.resolvers import equal_step_epochs
    assert equal_step_epochs("false", 15, 247, 50) == 15
    assert equal_step_epochs("true", 15, 247, None) == 15       # the whole split
    assert equal_step_epochs("true", 15, 247, 300) == 15        # never fewer than the epochs
    assert equal_step_epochs(True, 10, 100, 40) == 25
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        epochs = {}
        for split in ("full", "n200", "n100", "n50"):
            for equal in ("false", "true"):
                cfg = compose("train", overrides=["experiment=sampling_study", "preset=cpu_sweep",
                                                  f"split={split}", f"sampling.equal_steps={equal}"])
                epochs[split, equal] = (cfg.trainer.max_epochs, cfg.optim.scheduler.T_max)
        assert {k: v for k, v in epochs.items() if k[1] == "false"} == {
            (s, "false"): (15, 15) for s in ("full", "n200", "n100", "n50")}
        assert [epochs[s, "true"] for s in ("full", "n200", "n100", "n50")] == [(15, 15), (19, 19), (37, 37), (74, 74)]
        cfg = compose("train", overrides=["experiment=sampling_study", "sampling.equal_steps=yes"])
        with pytest.raises(InterpolationResolutionError, match="sampling.equal_steps=yes: must be true or false"):
            cfg.trainer.max_epochs


# ----------------------------------------------------------------------------- one source
#: Python functions driven by a top-level config, which must take their defaults from it.
CONFIG_FUNCTIONS = {
    "predict": ["semkp.inference.predict.predict_path", "semkp.inference.predict.predict_scan"],
    "evaluate": ["semkp.inference.evaluate.evaluate_dataset"],
    "preprocess": ["semkp.preprocess.preprocess_folder"],
    "robustness": ["semkp.robustness.run.Options"],         # a dataclass: its fields
    "annotate": ["semkp.annotate.predictions.ModelPredictions"],
    "experiment/robustness": ["semkp.robustness.run.Options"],
}


def _object(dotted: str):
    import importlib
    module, _, name = dotted.rpartition(".")
    return getattr(importlib.import_module(module), name)


def _python_defaults_of_yaml_keys() -> list[str]:
    """'file: key' wherever a YAML file sets a value that the Python it configures also
    defaults: `_target_` nodes (semkp classes) in every group, and CONFIG_FUNCTIONS."""
    import inspect
    import yaml
    found = []

    def check(where, fn, keys):
        sig = inspect.signature(fn)
        for k in keys:
            p = sig.parameters.get(k)
            if p is not None and p.default is not inspect.Parameter.empty:
                found.append(f"{where}: {k} (also defaulted by {fn.__module__}.{fn.__qualname__})")

    def walk(node, where):
        if isinstance(node, dict):
            target = node.get("_target_")
            if isinstance(target, str) and target.startswith("semkp."):
                obj = _object(target)
                init = obj.__init__ if isinstance(obj, type) else obj
                if getattr(init, "__module__", "").startswith("semkp"):
                    check(where, init, [k for k in node if not k.startswith("_")])
            for k, v in node.items():
                if k != "defaults":
                    walk(v, where)

    for path in sorted(CONF.rglob("*.yaml")):
        walk(yaml.safe_load(path.read_text()) or {}, str(path.relative_to(REPO)))
    for conf, fns in CONFIG_FUNCTIONS.items():
        data = yaml.safe_load((CONF / f"{conf}.yaml").read_text()) or {}
        data = data.get("robustness", data) if conf.startswith("experiment/") else data
        keys = [k for k in data if k not in ("defaults", "hydra", "ckpt", "input", "out", "root")]  # inputs, not defaults
        for fn in fns:
            check(f"conf/{conf}.yaml", _object(fn), keys)
    return found


def test_no_default_is_written_in_both_python_and_yaml():
    found = _python_defaults_of_yaml_keys()
    assert not found, "defaults written twice:\n" + "\n".join(found)


def test_python_takes_the_yaml_values():
    # what the Python API does without arguments is what the config files say
    from semkp import augment
    from semkp.cli import conf_values
    from semkp.models import backbone_config
    from semkp.inference.predict import predict_options
    from semkp.preprocess import preprocess_options
    import yaml
    assert augment.check_config(None) == yaml.safe_load((CONF / "aug" / "none.yaml").read_text())
    assert predict_options()["method"] == conf_values("predict")["method"]
    assert preprocess_options()["n_points"] == conf_values("preprocess")["n_points"]
    assert preprocess_options()["m"] == 6
    paper = backbone_config("pointnet2", "paper")
    assert paper["npoint"] == [2048, 512, 128, 32] and paper["width"] == 1.0
    assert backbone_config("kpconv", "cpu_sweep")["first_features"] == 32


def test_every_document_reference_points_inside_the_repository():
    import re
    hits = []
    for path in [*REPO.glob("*.md"), *REPO.glob("Makefile"), *(REPO / "docs").rglob("*.md"),
                 *(REPO / "semkp").rglob("*.py"), *CONF.rglob("*.yaml"),
                 *(REPO / "experiments").rglob("*.md"), *(REPO / "tests").rglob("*.py")]:
        if path.name == "test_config_layout.py":
            continue
        for i, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if re.search(r"\.\./shared", line):
                hits.append(f"{path.relative_to(REPO)}:{i}")
    assert not hits, hits


def test_no_module_is_over_450_lines():
    long = {str(p.relative_to(REPO)): n for p in (REPO / "semkp").rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 450}
    assert not long, long


def test_pyproject_lists_every_package():
    import tomllib
    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(REPO).parts) for p in (REPO / "semkp").rglob("__init__.py")}
    assert found | {"semkp.conf"} == listed
