"""Reading a multirun folder: its job folders (configs, metrics.csv or TensorBoard
events, status.json), the jobs never started (multirun.yaml), several sweeps as one."""
from __future__ import annotations

import json

import csv
import math
from pathlib import Path

import yaml

from semkp.errors import SemkpError
from semkp.report.jobs import CELL_KEY, CURVES, LOGGING_ONLY, Job, backbone_base


def _read_yaml(path: Path):
    try:
        return yaml.safe_load(path.read_text()) if path.is_file() else None
    except (OSError, yaml.YAMLError):
        return None


def _float(v) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def read_csv_metrics(path: Path) -> tuple[dict[str, dict[int, float]], dict[str, float]]:
    """Lightning's metrics.csv -> ({curve key: {epoch: value}}, {final key: value}).
    Rows per epoch hold train or val keys; test keys come in the last row(s). A resumed
    run may repeat an epoch: the later row wins."""
    curves: dict[str, dict[int, float]] = {k: {} for k in CURVES}
    final: dict[str, float] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            epoch = _float(row.get("epoch"))
            for key, raw in row.items():
                v = _float(raw)
                if v is None or key in ("epoch", "step"):
                    continue
                if key in curves and epoch is not None:
                    curves[key][int(epoch)] = v
                if key.startswith(("test/", "val/", "train/")):
                    final[key] = v  # last logged value of each key
    return curves, final


def read_tensorboard(folder: Path) -> tuple[dict[str, dict[int, float]], dict[str, float]]:
    """The same from TensorBoard event files (when the CSV logger was off)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(folder), size_guidance={"scalars": 0}).Reload()
    tags = set(acc.Tags().get("scalars", []))
    step_epoch = {e.step: int(e.value) for e in acc.Scalars("epoch")} if "epoch" in tags else {}
    curves: dict[str, dict[int, float]] = {k: {} for k in CURVES}
    final: dict[str, float] = {}
    for tag in tags:
        if not tag.startswith(("train/", "val/", "test/")):
            continue
        events = acc.Scalars(tag)
        if tag in curves:
            for i, e in enumerate(events):
                curves[tag][step_epoch.get(e.step, i)] = float(e.value)
        if events:
            final[tag] = float(events[-1].value)
    return curves, final


def _error_line(job_dir: Path) -> str:
    """The last line of a traceback in the job's error.log or Hydra log, if any."""
    for name in ("error.log", *sorted(p.name for p in job_dir.glob("*.log"))):
        p = job_dir / name
        if not p.is_file():
            continue
        lines = [ln.strip() for ln in p.read_text(errors="replace").splitlines() if ln.strip()]
        hits = [ln for ln in lines if ("Error" in ln or "error:" in ln or "Exception" in ln)
                and not ln.startswith(("File ", "Traceback"))]
        if hits:
            return hits[-1][:300]
    return ""


def read_robustness_rows(path: Path) -> dict[tuple[str, str], dict]:
    """(fault, severity) -> row of a semkp.robustness robustness.json ({} if absent or
    unreadable); each row also carries the checkpoint's low-confidence threshold."""
    try:
        data = json.loads(path.read_text())
        ck = data["checkpoints"][0]
        return {(r["fault"], r["severity"]): {**r, "threshold": ck.get("threshold")} for r in ck["rows"]}
    except (OSError, ValueError, KeyError, IndexError, TypeError):
        return {}


def read_job(job_dir: Path) -> Job:
    hydra_dir = job_dir / ".hydra"
    overrides = _read_yaml(hydra_dir / "overrides.yaml") or []
    hydra_cfg = _read_yaml(hydra_dir / "hydra.yaml") or {}
    choices = {k: str(v) for k, v in
               ((hydra_cfg.get("hydra") or {}).get("runtime", {}).get("choices") or {}).items()
               if v is not None}
    config = _read_yaml(hydra_dir / "config.yaml") or _read_yaml(job_dir / "config.yaml") or {}
    num = int(job_dir.name) if job_dir.name.isdigit() else -1
    if config.get("finetune_cell") is not None:  # experiment=finetune_study: a plain key, not a group
        choices.setdefault("finetune_cell", str(config["finetune_cell"]))
    job = Job(job_dir, num, [str(o) for o in overrides], choices, config,
              robustness=read_robustness_rows(job_dir / "robustness" / "robustness.json"))
    if (job_dir / "csv" / "metrics.csv").is_file():
        job.curves, job.final = read_csv_metrics(job_dir / "csv" / "metrics.csv")
    elif any((job_dir / "tensorboard").rglob("events.out.tfevents.*")):
        job.curves, job.final = read_tensorboard(job_dir / "tensorboard")
    status = _read_yaml(job_dir / "status.json")  # JSON is YAML
    if isinstance(status, dict):
        job.status = "ok" if status.get("status") in ("ok", "success") else "failed"
        job.error = str(status.get("error") or "")
        job.code = status.get("code") if isinstance(status.get("code"), dict) else {}
        for k, v in (status.get("metrics") or {}).items():
            if _float(v) is not None:
                job.final.setdefault(k, _float(v))
    elif any(k.startswith("test/") for k in job.final):
        job.status = "ok"  # an older semkp.train without status.json
    elif job.final:
        job.status, job.error = "incomplete", "no test metrics and no status.json (killed, or still running)"
    else:
        job.status = "failed"
    if job.status == "failed" and not job.error:
        job.error = _error_line(job_dir) or "no metrics and no status.json"
    return job


def _expected_overrides(sweep_dir: Path) -> list[list[str]] | None:
    """Each job's override list as the sweep defined it (multirun.yaml), or None."""
    path = sweep_dir / "multirun.yaml"
    if not path.is_file():
        return None
    try:
        from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
        from hydra.core.override_parser.overrides_parser import OverridesParser
        from omegaconf import OmegaConf

        cfg = OmegaConf.load(path)
        params = OmegaConf.to_container(cfg.hydra.sweeper.params, resolve=True) or {}
        args = [f"{k}={v}" for k, v in params.items()] + list(cfg.hydra.overrides.task)
        parsed = OverridesParser.create().parse_overrides(args)
        return [job for batch in BasicSweeper.split_arguments(parsed, None) for job in batch]
    except Exception:  # an older or foreign multirun.yaml: fall back to the job folders
        return None


def summary_of(path: Path) -> Path | None:
    """The summary.json a report input stands for: the file itself, or a folder that holds
    one and no job folders (a committed report, experiments/NAME/); else None."""
    if path.is_file() and path.name.endswith(".json"):
        return path
    if path.is_dir() and (path / "summary.json").is_file() and not any(
            d.is_dir() and (d / ".hydra").is_dir() for d in path.iterdir()):
        return path / "summary.json"
    return None


def read_summary(path: Path) -> list[Job]:
    """The jobs of a report's summary.json, as Jobs again: so a committed report can be
    merged with new runs (more seeds, other cells) after its run folders are gone.
    Summaries written before 2026-12-18 lack each job's kept config: its seed comes from
    the job, its epochs from the length of its validation curve."""
    try:
        data = json.loads(path.read_text())
        rows = data["jobs"]
        if not isinstance(rows, list):
            raise TypeError
    except (OSError, ValueError, KeyError, TypeError):
        raise SemkpError("not a summary.json of semkp.report (no list of jobs)", path) from None
    jobs = []
    for r in rows:
        curves = {k: {int(e): float(v) for e, v in c.items()} for k, c in (r.get("curves") or {}).items()}
        config = dict(r.get("config") or {})
        config.setdefault("seed", r.get("seed"))
        if "trainer" not in config and curves.get("val/loss"):
            config["trainer"] = {"max_epochs": len(curves["val/loss"])}
        robustness = {(row["fault"], row["severity"]): row for row in r.get("robustness") or []}
        job = Job(Path(r.get("dir", path.parent)), int(r.get("num", -1)), [str(o) for o in r.get("overrides") or []],
                  {k: str(v) for k, v in (r.get("choices") or {}).items()}, config,
                  status=str(r.get("status", "failed")), sweep=str(r.get("sweep") or ""),
                  code=r.get("code") or {}, error=str(r.get("error") or ""),
                  final={k: float(v) for k, v in (r.get("final") or {}).items() if _float(v) is not None},
                  curves=curves, robustness=robustness)
        jobs.append(job)
    return jobs


def read_sweep(sweep_dir: str | Path) -> list[Job]:
    """Every job of the multirun in `sweep_dir`, the ones never started as `missing`; a
    summary.json (or a report folder holding one) gives the jobs it recorded."""
    sweep_dir = Path(sweep_dir)
    if (summary := summary_of(sweep_dir)) is not None:
        return read_summary(summary)
    if not sweep_dir.is_dir():
        raise SemkpError("not a directory", sweep_dir)
    dirs = sorted((d for d in sweep_dir.iterdir() if d.is_dir() and (d / ".hydra").is_dir()),
                  key=lambda d: (not d.name.isdigit(), int(d.name) if d.name.isdigit() else 0, d.name))
    jobs = [read_job(d) for d in dirs]
    expected = _expected_overrides(sweep_dir)
    if not jobs and not expected:
        raise SemkpError("no job folders (with .hydra/) and no multirun.yaml: not a multirun "
                         "directory of semkp.train", sweep_dir)
    seen = {frozenset(j.overrides) for j in jobs}
    template = jobs[0] if jobs else None
    for i, ovr in enumerate(expected or []):
        if frozenset(ovr) in seen:
            continue
        choices = dict(template.choices) if template else {}
        # the sweep's task too, so a never-started job still shows in its sweep's table
        config = {"seed": template.seed, "task_name": template.config.get("task_name")} if template else {}
        for o in ovr:
            key, _, value = o.lstrip("+").partition("=")
            if key == "seed":
                config["seed"] = int(value) if value.lstrip("-").isdigit() else value
            elif "." not in key:
                choices[key] = value
        jobs.append(Job(sweep_dir / str(i), i, list(ovr), choices, config,
                        status="missing", error="never ran (no job folder)"))
    return jobs


def _epochs_of(job: Job) -> int | None:
    """The epochs a job was set to run. A job's stored config.yaml is unresolved: an
    interpolation is resolved within it, else the job's logged epochs stand in."""
    value = (job.config.get("trainer") or {}).get("max_epochs")
    if isinstance(value, str) and "${" in value:
        try:  # e.g. ${oc.select:sweep_epochs.short,50}: resolvable from the config itself
            from omegaconf import OmegaConf
            value = OmegaConf.create(job.config).trainer.max_epochs
        except Exception:  # refers to what only the live run had (hydra:...)
            value = len(job.curves.get("val/loss", {})) or None
    return value if isinstance(value, int) else None


def derive_cell(job: Job) -> str | None:
    """The Table I column a job of another sweep fills, from its aug and epochs: an
    ablation_aug job with aug=none (all) at the sweep's short epochs is the very run
    of table_rmse's none_50 (all_50) cell (the composed configs differ only in
    task_name and tags), and one at the long epochs is none_150 (all_150). None when
    it fills no column."""
    aug = job.get("aug")
    epochs = _epochs_of(job)
    if aug not in ("none", "all") or epochs is None:
        return None
    lengths = job.config.get("sweep_epochs") or {}  # conf/train.yaml's; runs before 2026-12-17: cpu_sweep's only
    short, long_ = lengths.get("short", 50), lengths.get("long", 150)
    if epochs == short:
        return f"{aug}_50"
    if epochs == long_:
        return f"{aug}_150"
    return None


def _drop_repeats(jobs: list[Job]) -> None:
    """Mark as superseded every ok job that repeats an earlier one: the same overrides and
    the same final metrics. That is one run given twice, e.g. a committed summary and the
    run folder it was made from; counted twice it would be two seeds of one cell. Two
    runs with the same overrides and different results (a rerun on other code) both stay."""
    first: dict[tuple, Job] = {}
    for j in jobs:
        if j.status != "ok":
            continue
        key = (frozenset(j.overrides), tuple(sorted(j.final.items())))
        if key in first:
            j.status = "superseded"
            j.error = f"the same run as {first[key].label}, given twice"
        else:
            first[key] = j


def _value_overrides(job: Job) -> set[str]:
    """The job's overrides that set a config value (a dotted key such as
    aug.calibration.rotation_sigma=0.003), not a config group (backbone=kpconv,
    experiment/table_rmse_cell=all_150), a seed, Hydra's own settings or a logging switch."""
    out = set()
    for o in job.overrides:
        key = o.lstrip("+~").partition("=")[0]
        if "." in key and not key.startswith("hydra.") and key not in LOGGING_ONLY:
            out.add(o)
    return out


def split_variants(jobs: list[Job]) -> None:
    """Give jobs that ran other values than the rest rows of their own. A value override
    that not every job has (e.g. aug.calibration.rotation_sigma=0.003 in one of two
    sweeps) joins the job's backbone choice, "kpconv [aug.calibration.rotation_sigma=0.003]",
    which every table, comparison and figure groups by: without it such jobs would pool
    with the others into one cell as if they were more seeds of it. Idempotent (a
    committed summary's choices already hold the variant)."""
    own = [_value_overrides(j) for j in jobs]
    common = set.intersection(*own) if own else set()
    for j, values in zip(jobs, own):
        if "backbone" not in j.choices:
            continue
        base = backbone_base(j.choices["backbone"])
        extra = " ".join(sorted(values - common))
        j.choices["backbone"] = f"{base} [{extra}]" if extra else base


def read_sweeps(sweep_dirs: list[str | Path]) -> list[Job]:
    """The jobs of one or several multiruns, each tagged with its folder's name when
    there are several. When one of them is a table_rmse sweep, the jobs of the others
    that run one of Table I's settings (derive_cell) join its table: so Table I's
    first two columns can come from an ablation_aug sweep, and only the 150-epoch
    column needs its own runs."""
    dirs = [Path(d) for d in sweep_dirs]
    # a summary.json is labelled by its folder (experiments/NAME/summary.json -> NAME)
    label = lambda d: d.parent.name if d.is_file() else d.name
    if len({label(d) for d in dirs}) != len(dirs):  # job labels are <folder name>/<job>
        raise SemkpError("two multirun directories have the same folder name (or one is "
                         "named twice); the report labels jobs by it", dirs[0])
    jobs: list[Job] = []
    for d in dirs:
        sweep_jobs = read_sweep(d)
        if len(dirs) > 1:
            nested = summary_of(d) is not None  # a summary of several sweeps keeps its own labels
            for j in sweep_jobs:
                j.sweep = f"{label(d)}/{j.sweep}" if nested and j.sweep else label(d)
        jobs += sweep_jobs
    if len(dirs) > 1:
        _drop_repeats(jobs)
        # a rerun of a failed job (same overrides) in a later sweep replaces it
        ok = {frozenset(j.overrides) for j in jobs if j.status == "ok"}
        for j in jobs:
            if j.status != "ok" and frozenset(j.overrides) in ok:
                j.error = f"{j.status}, rerun in another sweep: {j.error}".rstrip(": ")
                j.status = "superseded"
    if len(dirs) > 1 and any(j.task == "table_rmse" for j in jobs):
        for j in jobs:
            if CELL_KEY not in j.choices and (cell := derive_cell(j)):
                j.choices[CELL_KEY] = cell
    split_variants(jobs)
    return jobs
