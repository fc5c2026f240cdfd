"""`python -m semkp.report DIR [DIR ...] [name=NAME] [experiments=PATH|none]`: tables and plots of sweeps.

DIR is a Hydra multirun directory of `semkp.train` (conf/experiment/*.yaml): a
`multirun.yaml` and one folder per job holding `.hydra/{overrides,hydra,config}.yaml`,
`csv/metrics.csv` (the CSVLogger) or `tensorboard/` events, and `status.json` (written
by semkp.train at the end of every run). Writes DIR/report/ and experiments/NAME/:

- `report.md`: the tables in the paper's layout that the sweep's keys allow
  - Table I (`table_rmse`): test keypoint RMSE (cm) per backbone x setting;
  - Table II (`sampling_study`): test MSE of the heat targets x 10^-3, "with / without"
    augmentation per training-set size;
  - ablation (`aug` swept): final train / validation / test loss and RMSE per aug;
  - robustness (`experiment=robustness`, each job's RUN/robustness/robustness.json from
    semkp.robustness): per backbone, fault and severity the affected keypoints' RMSE
    against their clean RMSE, the share flagged and the AUROC, per aug, beside the
    paper's claim on the heat;
  - every job, with its overrides and status (a failed one with its error line);
- `loss_curves.png`: train (dashed) and validation (solid) loss per epoch, log scale, one
  line per setting (augmentation), one panel per backbone; the test loss of the final
  model is a star at its last epoch (the test cohort is evaluated once, after fitting);
- `summary.json`: the same numbers for scripts.

Several seeds per cell are shown as mean +- sd (n) and a shaded band (min..max). A cell
whose jobs all failed reads FAILED, one never started MISSING: never a silent gap.
NAME is the experiment's `task_name` (ablation_aug, table_rmse, sampling_study), with
`_<preset>` appended unless the preset is `paper` (so the cpu and paper runs do not
overwrite each other).

Several DIRs make one report (written to DIR1/../report_NAME/): seeds or cells added
later in another multirun, or Table I from an ablation_aug sweep (its aug=none and
aug=all jobs are table_rmse's none_50 and all_50 runs) plus a table_rmse sweep of the
150-epoch column alone (`experiment/table_rmse_cell=all_150`).
"""
from __future__ import annotations

import csv
import json
import math
import sys
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path

import numpy as np
import yaml

from semkp.errors import SemkpError

#: The paper's numbers (Falque et al. 2023, real cattle), keyed as the report's cells.
PAPER_TABLE_I = {  # keypoint RMSE, cm
    "pointnet2": {"none_50": 7.02, "all_50": 5.76, "all_150": 5.60},
    "kpconv": {"none_50": 7.15, "all_50": 6.41, "all_150": 5.98},
}
PAPER_TABLE_II = {  # test MSE x 10^-3, (with, without) augmentation
    "pointnet2": {"n200": (0.90, 1.01), "n100": (0.88, 1.31), "n50": (0.94, 1.41)},
    "kpconv": {"n200": (1.12, 1.32), "n100": (1.17, 1.50), "n50": (1.13, 1.76)},
}
BACKBONE_NAMES = {"pointnet2": "PointNet++", "kpconv": "KPConv"}
AUG_ORDER = ["none", "calibration", "dropout", "scale", "flip", "shear_forward", "shear_sideway", "all"]
SPLIT_ORDER = ["full", "n200", "n100", "n50"]
CELL_ORDER = ["none_50", "all_50", "all_150"]
CELL_KEY = "experiment/table_rmse_cell"
CURVES = ("train/loss", "val/loss", "val/kp_rmse", "test_curve/loss")
#: The paper's example (Sec. IV): with camera dropout in training, the peak heat of a
#: keypoint whose cameras are missing falls from 0.79 to 0.45.
PAPER_HEAT_DROP = (0.79, 0.45)


@dataclass
class Job:
    """One job folder of a multirun: what it ran and what it measured."""
    dir: Path
    num: int
    overrides: list[str]
    choices: dict[str, str]
    config: dict
    status: str = "failed"            # ok | failed | incomplete | missing | superseded
    sweep: str = ""                   # the multirun folder's name, when a report reads several
    code: dict = field(default_factory=dict)  # status.json's code version (semkp.provenance)
    error: str = ""
    final: dict[str, float] = field(default_factory=dict)   # test/..., val/kp_rmse_best, ...
    curves: dict[str, dict[int, float]] = field(default_factory=dict)  # key -> {epoch: value}

    @property
    def seed(self):
        return self.config.get("seed")

    @property
    def task(self) -> str:
        return str(self.config.get("task_name") or "")

    @property
    def label(self) -> str:
        return f"{self.sweep}/{self.num}" if self.sweep else str(self.num)

    def get(self, key: str, default=None):
        return self.choices.get(key, default)


# ----------------------------------------------------------------------------- reading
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
    job = Job(job_dir, num, [str(o) for o in overrides], choices, config)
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


def read_sweep(sweep_dir: str | Path) -> list[Job]:
    """Every job of the multirun in `sweep_dir`, the ones never started as `missing`."""
    sweep_dir = Path(sweep_dir)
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
        config = {"seed": template.seed} if template else {}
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
    task_name and tags). None when it fills no column."""
    aug = job.get("aug")
    epochs = _epochs_of(job)
    if aug not in ("none", "all") or epochs is None:
        return None
    lengths = job.config.get("sweep_epochs") or {}
    short, long_ = lengths.get("short", 50), lengths.get("long", 150)
    if epochs == short:
        return f"{aug}_50"
    if epochs == long_ and aug == "all":
        return "all_150"
    return None


def read_sweeps(sweep_dirs: list[str | Path]) -> list[Job]:
    """The jobs of one or several multiruns, each tagged with its folder's name when
    there are several. When one of them is a table_rmse sweep, the jobs of the others
    that run one of Table I's settings (derive_cell) join its table: so Table I's
    first two columns can come from an ablation_aug sweep, and only the 150-epoch
    column needs its own runs."""
    dirs = [Path(d) for d in sweep_dirs]
    if len({d.name for d in dirs}) != len(dirs):  # job labels are <folder name>/<job>
        raise SemkpError("two multirun directories have the same folder name (or one is "
                         "named twice); the report labels jobs by it", dirs[0])
    jobs: list[Job] = []
    for d in dirs:
        sweep_jobs = read_sweep(d)
        if len(dirs) > 1:
            for j in sweep_jobs:
                j.sweep = d.name
        jobs += sweep_jobs
    if len(dirs) > 1:  # a rerun of a failed job (same overrides) in a later sweep replaces it
        ok = {frozenset(j.overrides) for j in jobs if j.status == "ok"}
        for j in jobs:
            if j.status != "ok" and frozenset(j.overrides) in ok:
                j.error = f"{j.status}, rerun in another sweep: {j.error}".rstrip(": ")
                j.status = "superseded"
    if len(dirs) > 1 and any(j.task == "table_rmse" for j in jobs):
        for j in jobs:
            if CELL_KEY not in j.choices and (cell := derive_cell(j)):
                j.choices[CELL_KEY] = cell
    return jobs


# ----------------------------------------------------------------------------- numbers
def _stat(values: list[float], scale: float = 1.0, digits: int = 2) -> str:
    if not values:
        return ""
    v = np.asarray(values) * scale
    if len(v) == 1:
        return f"{v[0]:.{digits}f}"
    return f"{v.mean():.{digits}f} ± {v.std(ddof=1):.{digits}f} (n={len(v)})"


def cell_text(jobs: list[Job], key: str, scale: float = 1.0, digits: int = 2) -> str:
    """mean ± sd of `key` over the ok jobs of a cell; FAILED / MISSING when none is."""
    if not jobs:
        return "MISSING"
    vals = [j.final[key] for j in jobs if j.status == "ok" and key in j.final]
    bad = [j for j in jobs if j.status != "ok"]
    if not vals:
        kinds = {j.status for j in jobs}
        return "MISSING" if kinds == {"missing"} else "FAILED"
    text = _stat(vals, scale, digits)
    if bad:
        text += f" ({len(bad)} of {len(jobs)} FAILED)"
    return text


def _order(values, preferred):
    values = set(values)
    return [v for v in preferred if v in values] + sorted(values - set(preferred))


def _select(jobs: list[Job], **keys) -> list[Job]:
    return [j for j in jobs if all(j.get(k) == v for k, v in keys.items())]


def _epochs(jobs: list[Job]) -> str:
    """The epochs the jobs were set to run; a config value that is an interpolation (the
    job's config.yaml is stored unresolved) is replaced by the epochs the job logged."""
    e = {_epochs_of(j) for j in jobs}
    return "/".join(str(x) for x in sorted(e - {None}))


def table_rmse(jobs: list[Job]) -> str:
    cells = _order({j.get(CELL_KEY) for j in jobs}, CELL_ORDER)
    backbones = _order({j.get("backbone") for j in jobs}, list(BACKBONE_NAMES))
    label = lambda c: ("no augmentation" if c.startswith("none") else "augmentation") + \
        f", {_epochs(_select(jobs, **{CELL_KEY: c}))} epochs"
    head = "| backbone | " + " | ".join(label(c) for c in cells) + " |"
    rows = [head, "|---" * (len(cells) + 1) + "|"]
    for b in backbones:
        rows.append(f"| {BACKBONE_NAMES.get(b, b)} | " + " | ".join(
            cell_text(_select(jobs, backbone=b, **{CELL_KEY: c}), "test/kp_rmse") for c in cells) + " |")
    for b in backbones:
        if b in PAPER_TABLE_I:
            rows.append(f"| *paper, {BACKBONE_NAMES[b]}* (50 / 50 / 150 epochs, real cattle) | "
                        + " | ".join(f"*{PAPER_TABLE_I[b][c]:.2f}*" if c in PAPER_TABLE_I[b] else "" for c in cells) + " |")
    return ("### Table I: keypoint RMSE on the test cohort (cm)\n\n"
            "Best checkpoint (by val/kp_rmse), argmax of each heat channel.\n\n" + "\n".join(rows))


def table_sampling(jobs: list[Job]) -> str:
    splits = _order({j.get("split") for j in jobs}, SPLIT_ORDER)
    backbones = _order({j.get("backbone") for j in jobs}, list(BACKBONE_NAMES))
    n_of = {s: ((_select(jobs, split=s) or [None])[0].config.get("split", {}) or {}).get("n_train")
            if _select(jobs, split=s) else None for s in splits}
    head = "| backbone | " + " | ".join(f"{n_of[s] or s} samples" for s in splits) + " |"
    rows = [head, "|---" * (len(splits) + 1) + "|"]
    for b in backbones:
        rows.append(f"| {BACKBONE_NAMES.get(b, b)} | " + " | ".join(
            cell_text(_select(jobs, backbone=b, split=s, aug="all"), "test/loss", 1e3)
            + " / " + cell_text(_select(jobs, backbone=b, split=s, aug="none"), "test/loss", 1e3)
            for s in splits) + " |")
    for b in backbones:
        if b in PAPER_TABLE_II:
            rows.append(f"| *paper, {BACKBONE_NAMES[b]}* (real cattle) | " + " | ".join(
                "*{:.2f} / {:.2f}*".format(*PAPER_TABLE_II[b][s]) if s in PAPER_TABLE_II[b] else ""
                for s in splits) + " |")
    return ("### Table II: test MSE of the heat targets (x 10^-3), with / without augmentation\n\n"
            "`test/loss`: mean squared error of the predicted heat against the targets on the test "
            "cohort (other calibration, never augmented, every point), best checkpoint. Training "
            f"epochs: {_epochs(jobs)}.\n\n" + "\n".join(rows))


def table_ablation(jobs: list[Job]) -> str:
    augs = _order({j.get("aug") for j in jobs}, AUG_ORDER)
    backbones = _order({j.get("backbone") for j in jobs}, list(BACKBONE_NAMES))
    cols = [("train/loss", 1e3, "train loss x1e-3"), ("val/loss", 1e3, "val loss x1e-3"),
            ("test/loss", 1e3, "test loss x1e-3"), ("test/kp_rmse", 1.0, "test RMSE cm")]
    out = [f"### Ablation: final losses per augmentation ({_epochs(jobs)} epochs)\n\n"
           "train: last epoch, on augmented training scans (train_points each); val: last epoch, "
           "held-out training-cohort scans, not augmented; test: the test cohort with the best "
           "checkpoint."]
    for b in backbones:
        rows = [f"**{BACKBONE_NAMES.get(b, b)}**\n", "| aug | " + " | ".join(c[2] for c in cols) + " |",
                "|---" * (len(cols) + 1) + "|"]
        for a in augs:
            sel = _select(jobs, backbone=b, aug=a)
            rows.append(f"| {a} | " + " | ".join(cell_text(sel, k, s) for k, s, _ in cols) + " |")
        out.append("\n".join(rows))
    return "\n\n".join(out)


def _robustness_rows(job: Job) -> dict[tuple[str, str], dict]:
    """(fault, severity) -> row of the job's RUN/robustness/robustness.json ({} if none);
    each row also carries the checkpoint's low-confidence threshold."""
    try:
        data = json.loads((job.dir / "robustness" / "robustness.json").read_text())
        ck = data["checkpoints"][0]
        return {(r["fault"], r["severity"]): {**r, "threshold": ck.get("threshold")} for r in ck["rows"]}
    except (OSError, ValueError, KeyError, IndexError, TypeError):
        return {}


def table_robustness(jobs: list[Job]) -> str:
    """Per backbone: each fault's affected RMSE (x its clean RMSE), flagged share and
    AUROC per aug (mean over a cell's seeds), then the paper's heat claim."""
    backbones = _order({j.get("backbone") for j in jobs}, list(BACKBONE_NAMES))
    augs = _order({j.get("aug") for j in jobs}, AUG_ORDER)
    rows_of = {j.label: _robustness_rows(j) for j in jobs if j.status == "ok"}
    mean = lambda vs: float(np.mean(vs)) if vs else None
    fmt = lambda v, d=2: "" if v is None else f"{v:.{d}f}"
    out = ["### Robustness to faults of the rig\n\n"
           "Each job's best checkpoint on the test cohort under the faults of `semkp.faults` "
           "(RUN/robustness/robustness.md has every column). Cell: RMSE of the affected keypoints "
           "in cm (x the same keypoints clean) · share of them flagged low-confidence (the "
           "checkpoint's threshold, calibrated on the validation scans under faults) · AUROC of "
           "1 - peak heat for \"error > 10 cm\" over all keypoints. Mean over seeds."]
    for b in backbones:
        cells = {a: [rows_of[j.label] for j in _select(jobs, backbone=b, aug=a)
                     if rows_of.get(j.label)] for a in augs}
        keys = list(dict.fromkeys(k for a in augs for rs in cells[a] for k in rs))
        if not keys:
            out.append(f"**{BACKBONE_NAMES.get(b, b)}**: no robustness results (RUN/robustness/"
                       "robustness.json) in its jobs.")
            continue
        lines = [f"**{BACKBONE_NAMES.get(b, b)}**\n", "| fault | severity | " + " | ".join(augs) + " |",
                 "|---" * (len(augs) + 2) + "|"]
        for key in keys:
            vals = []
            for a in augs:
                rs = [r[key] for r in cells[a] if key in r]
                if not rs:
                    vals.append("MISSING" if not _select(jobs, backbone=b, aug=a) or not cells[a] else "")
                    continue
                aff = [r for r in rs if r.get("affected")]
                if aff:
                    e = mean([r["rmse_affected_cm"] for r in aff if r.get("rmse_affected_cm") is not None])
                    c = mean([r["rmse_affected_clean_cm"] for r in aff if r.get("rmse_affected_clean_cm")])
                    flag = mean([r["flagged_affected"] for r in aff if r.get("flagged_affected") is not None])
                    text = f"{fmt(e)} (x{fmt(e / c if e is not None and c else None)}) · {fmt(flag)}"
                else:  # clean, or no keypoint affected: all keypoints
                    text = fmt(mean([r["rmse_all_cm"] for r in rs if r.get("rmse_all_cm") is not None])) \
                        + " (all) · -"
                au = mean([r["auroc"] for r in rs if r.get("auroc") is not None])
                vals.append(f"{text} · {fmt(au) or 'n/a'}")
            lines.append(f"| {key[0]} | {key[1]} | " + " | ".join(vals) + " |")
        out.append("\n".join(lines))
        # the paper's claim: the heat of an occluded keypoint falls (with dropout in training)
        claim = [f"*Paper's claim* (real cattle): with camera dropout in training the peak heat of a "
                 f"keypoint whose cameras are missing falls from {PAPER_HEAT_DROP[0]} to "
                 f"{PAPER_HEAT_DROP[1]}. Here ({BACKBONE_NAMES.get(b, b)}, drop_keypoint, the "
                 "occluded keypoint's cameras dropped): mean peak heat clean -> occluded, share "
                 "flagged (below the calibrated threshold), occluded RMSE x clean (goal: <= 1.5 x "
                 "and >= 90 % flagged):\n",
                 "| aug | severity | heat clean -> occluded | threshold | flagged | RMSE x clean | goal |",
                 "|---|---|---|---|---|---|---|"]
        for a in augs:
            for key in [k for k in keys if k[0] == "drop_keypoint"]:
                rs = [r[key] for r in cells[a] if key in r and r[key].get("affected")]
                if not rs:
                    continue
                hc, h = mean([r["heat_affected_clean"] for r in rs]), mean([r["heat_affected"] for r in rs])
                flag = mean([r["flagged_affected"] for r in rs])
                ratio = mean([r["rmse_affected_cm"] / r["rmse_affected_clean_cm"] for r in rs
                              if r.get("rmse_affected_clean_cm")])
                ok = ratio is not None and flag is not None and ratio <= 1.5 and flag >= 0.9
                thr = mean([r["threshold"] for r in rs if r.get("threshold") is not None])
                claim.append(f"| {a} | {key[1]} | {fmt(hc)} -> {fmt(h)} | {fmt(thr)} | {fmt(flag)} | "
                             f"{fmt(ratio)} | {'met' if ok else 'not met'} |")
        if len(claim) > 3:
            out.append("\n".join(claim))
    return "\n\n".join(out)


def finetune_cell(job: Job) -> tuple[str, int | None] | None:
    """(arm, N) of an experiment=finetune_study job: arm zero_shot | scratch | finetune,
    N its target training scans (None: zero-shot); None for other jobs."""
    cell = job.config.get("finetune_cell")
    if cell is None:
        for o in job.overrides:  # a missing job has only its overrides
            if o.startswith("finetune_cell="):
                cell = o.split("=", 1)[1]
    spec = (job.config.get("finetune_cells") or {}).get(cell) if cell else None
    if spec is None and cell:  # scratch_25 -> (scratch, 25)
        arm, _, n = str(cell).rpartition("_")
        spec = {"arm": "zero_shot", "n": None} if cell == "zero_shot" else {"arm": arm, "n": int(n) if n.isdigit() else None}
    if not spec:
        return None
    return str(spec.get("arm")), (int(spec["n"]) if spec.get("n") is not None else None)


def _finetune_curves(jobs: list[Job]) -> dict[str, dict[int | None, list[float]]]:
    """arm -> N -> test/kp_rmse of its ok jobs (one per seed)."""
    out: dict[str, dict[int | None, list[float]]] = {}
    for j in jobs:
        cell = finetune_cell(j)
        if cell and j.status == "ok" and "test/kp_rmse" in j.final:
            out.setdefault(cell[0], {}).setdefault(cell[1], []).append(j.final["test/kp_rmse"])
    return out


def annotations_matched(scratch: dict[int, float], rmse: float) -> float | None:
    """The N at which training from scratch reaches `rmse`, by linear interpolation of
    RMSE in log N between the measured scratch points (mean over seeds); None when
    `rmse` is outside their range."""
    pts = sorted((n, v) for n, v in scratch.items() if n)
    for (n0, v0), (n1, v1) in zip(pts, pts[1:]):
        lo, hi = min(v0, v1), max(v0, v1)
        if lo <= rmse <= hi and v0 != v1:
            t = (rmse - v0) / (v1 - v0)
            return float(np.exp(np.log(n0) + t * (np.log(n1) - np.log(n0))))
    return None


def table_finetune(jobs: list[Job]) -> str:
    """Test RMSE against N from scratch and from the bundled model, the zero-shot point,
    and how many scratch annotations each fine-tuned N matches."""
    cells = {finetune_cell(j) for j in jobs} - {None}
    ns = sorted({n for _, n in cells if n is not None})
    pick = lambda arm, n: [j for j in jobs if finetune_cell(j) == (arm, n)]
    curves = _finetune_curves(jobs)
    scratch = {n: float(np.mean(v)) for n, v in curves.get("scratch", {}).items() if n}
    rows = ["| target training scans | from scratch | from the bundled model | fine-tuned N matches scratch at |",
            "|---|---|---|---|"]
    if any(arm == "zero_shot" for arm, _ in cells):
        rows.append(f"| 0 (zero-shot: the bundled model) | | {cell_text(pick('zero_shot', None), 'test/kp_rmse')} | |")
    for n in ns:
        ft = curves.get("finetune", {}).get(n)
        match = ""
        if ft:
            m = float(np.mean(ft))
            at = annotations_matched(scratch, m)
            if at is not None:
                match = f"N = {at:.0f} ({at - n:+.0f} scans)"
            elif scratch:
                best, worst = min(scratch.values()), max(scratch.values())
                match = (f"beyond N = {max(scratch)} (better than every scratch run)" if m < best else
                         f"below N = {min(scratch)} (worse than every scratch run)" if m > worst else "")
        rows.append(f"| {n} | {cell_text(pick('scratch', n), 'test/kp_rmse')} | "
                    f"{cell_text(pick('finetune', n), 'test/kp_rmse')} | {match} |")
    steps = sorted({str(j.config.get("finetune_steps")) for j in jobs
                    if finetune_cell(j) and j.config.get("finetune_steps") is not None})
    return ("### Fine-tuning on a few target scans: test RMSE (cm)\n\n"
            "Keypoint RMSE (argmax, cm) on the target test cohort, the weights after the last step "
            f"(no validation scans); every training job ran {'/'.join(steps) or 'the same number of'} "
            "optimiser steps. Last column: the number of target scans training from scratch needs for "
            "the fine-tuned RMSE (log-linear between the measured scratch points; +k: k annotations "
            "saved). Plot: `finetune_rmse.png`.\n\n" + "\n".join(rows))


def finetune_figure(jobs: list[Job], title: str = ""):
    """Test RMSE against N (log x): from scratch and from the bundled model (mean, bars:
    min..max over seeds), the zero-shot RMSE as a horizontal line."""
    from semkp.viz import plt
    curves = _finetune_curves(jobs)
    fig, ax = plt.subplots(figsize=(6.4, 4.4), layout="constrained")
    for arm, label, style in (("scratch", "from scratch", "o-"), ("finetune", "from the bundled model", "s-")):
        pts = sorted((n, v) for n, v in curves.get(arm, {}).items() if n)
        if not pts:
            continue
        x = np.array([n for n, _ in pts])
        mean = np.array([np.mean(v) for _, v in pts])
        err = np.array([[np.mean(v) - min(v), max(v) - np.mean(v)] for _, v in pts]).T
        ax.errorbar(x, mean, yerr=err, fmt=style, capsize=3, label=label)
    zero = curves.get("zero_shot", {}).get(None)
    if zero:
        ax.axhline(float(np.mean(zero)), ls="--", color="k", lw=1,
                   label=f"zero-shot (bundled model): {np.mean(zero):.2f} cm")
    ax.set_xscale("log")
    ns = sorted({n for c in curves.values() for n in c if n})
    if ns:
        ax.set_xticks(ns, [str(n) for n in ns])
        ax.minorticks_off()
    ax.set_xlabel("annotated target training scans N")
    ax.set_ylabel("test keypoint RMSE (cm)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title((title + ": " if title else "") + "target test cohort; bars: min..max over seeds", fontsize=9)
    return fig


def _shared_overrides(jobs: list[Job]) -> set[str]:
    """Overrides every job has (the command line's); the rest are the sweep's own."""
    common = set.intersection(*(set(j.overrides) for j in jobs)) if jobs else set()
    return common


def table_jobs(jobs: list[Job]) -> str:
    common = _shared_overrides(jobs)
    rows = ["Overrides shared by every job: `" + " ".join(o for o in (jobs[0].overrides if jobs else []) if o in common)
            + "`; below, each job's own.\n",
            "| job | overrides | status | epochs run | test/loss x1e-3 | test/kp_rmse cm | val/kp_rmse_best cm | error |",
            "|---|---|---|---|---|---|---|---|"]
    sweeps = list(dict.fromkeys(j.sweep for j in jobs))
    for j in sorted(jobs, key=lambda j: (sweeps.index(j.sweep), j.num)):
        f = lambda k, s=1.0: f"{j.final[k] * s:.3f}" if k in j.final else ""
        ran = len(j.curves.get("val/loss", {})) or ""
        status = j.status.upper() if j.status != "ok" else "ok"
        err = j.error.replace("|", "\\|")
        rows.append(f"| {j.label} | `{' '.join(o for o in j.overrides if o not in common)}` | {status} | {ran} | {f('test/loss', 1e3)} | "
                    f"{f('test/kp_rmse')} | {f('val/kp_rmse_best')} | {err} |")
    return "### Jobs\n\n" + "\n".join(rows)


# ----------------------------------------------------------------------------- plot
def _line_key(jobs: list[Job]) -> list[str]:
    """The choices that vary across jobs, besides backbone and seed: one line per value."""
    if len({j.get(CELL_KEY) for j in jobs}) > 1:
        return [CELL_KEY]  # a Table I column fixes its aug: no aug x cell product
    keys = []
    for k in ("aug", "split", CELL_KEY, "finetune_cell"):
        if len({j.get(k) for j in jobs}) > 1:
            keys.append(k)
    return keys or ["aug"]


def loss_figure(jobs: list[Job], title: str = ""):
    """Train (dashed) and test (solid) loss per epoch, log y, a panel per backbone, as in
    the paper's figure, where the runs logged a test curve (data.test_curve); else the
    validation loss is the solid line. With a test curve the validation loss is dotted."""
    from semkp.viz import plt

    backbones = _order({j.get("backbone") for j in jobs}, list(BACKBONE_NAMES))
    keys = _line_key(jobs)
    orders = {"aug": AUG_ORDER, "split": SPLIT_ORDER, CELL_KEY: CELL_ORDER}
    labels = list(product(*[_order({j.get(k) for j in jobs}, orders.get(k, [])) for k in keys]))
    colors = plt.get_cmap("tab10" if len(labels) <= 10 else "tab20").colors
    rows = -(-len(labels) // 3)  # legend rows under each panel (3 entries a row)
    fig, axes = plt.subplots(1, len(backbones), figsize=(6.6 * len(backbones), 4.8 + 0.2 * rows),
                             squeeze=False, layout="constrained")
    for ax, b in zip(axes[0], backbones):
        has_test_curve = any(j.curves.get("test_curve/loss") for j in _select(jobs, backbone=b))
        styles = (("train/loss", "--", 1.4), ("test_curve/loss", "-", 1.4), ("val/loss", ":", 1.0)) \
            if has_test_curve else (("train/loss", "--", 1.4), ("val/loss", "-", 1.4))
        solid = styles[1][0]
        for i, lab in enumerate(labels):
            sel = _select(jobs, backbone=b, **dict(zip(keys, lab)))
            name = " ".join(lab)
            if not sel or all(j.status == "missing" for j in sel):
                ax.plot([], [], color=colors[i % len(colors)], label=f"{name} (MISSING)")
                continue
            bad = sum(j.status != "ok" for j in sel)
            if bad:
                name += f" ({bad} of {len(sel)} FAILED)"
            for key, style, lw in styles:
                series = [j.curves.get(key, {}) for j in sel if j.curves.get(key)]
                if not series:
                    continue
                epochs = sorted(set().union(*series))
                m = np.array([[s.get(e, np.nan) for e in epochs] for s in series])
                x = np.asarray(epochs) + 1
                mean = np.nanmean(m, axis=0)
                ax.plot(x, mean, style, color=colors[i % len(colors)], lw=lw,
                        label=name if key == solid or not any(j.curves.get(solid) for j in sel) else None)
                if len(series) > 1:
                    ax.fill_between(x, np.nanmin(m, axis=0), np.nanmax(m, axis=0),
                                    color=colors[i % len(colors)], alpha=0.15, lw=0)
            if not any(j.curves.get("val/loss") or j.curves.get("train/loss") for j in sel):
                ax.plot([], [], "*", color=colors[i % len(colors)], label=f"{name} (no curves logged)")
            tests = [(max(j.curves.get("val/loss") or {0: 0}) + 1, j.final["test/loss"])
                     for j in sel if j.status == "ok" and "test/loss" in j.final]
            if tests:
                ax.plot(np.mean([t[0] for t in tests]), np.mean([t[1] for t in tests]), "*",
                        color=colors[i % len(colors)], ms=9, mec="k", mew=0.5)
        ax.set_yscale("log")
        ax.xaxis.set_major_locator(plt.MaxNLocator(integer=True))
        ax.set_xlabel("epoch")
        ax.set_ylabel("MSE loss")
        ax.set_title(BACKBONE_NAMES.get(b, b) + (": train dashed, test solid, validation dotted"
                     if has_test_curve else ": train dashed, validation solid"), fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        # under the panel, not over the curves (8 augmentations fill the plot)
        ax.legend(fontsize=7, ncol=3, title=" / ".join(k.split("/")[-1] for k in keys), title_fontsize=7,
                  loc="upper center", bbox_to_anchor=(0.5, -0.14), frameon=False)
    fig.suptitle((title + "\n" if title else "") + "MSE per epoch; star: the whole test cohort "
                 "with the best checkpoint; band: min..max over seeds", fontsize=9)
    return fig


# ----------------------------------------------------------------------------- report
def experiment_name(jobs: list[Job], sweep_dir: Path) -> str:
    real = [j for j in jobs if j.config] or jobs
    cfg = real[0].config if real else {}
    task = cfg.get("task_name")
    if not task or task in ("train", "debug"):
        tags = [t for t in (cfg.get("tags") or []) if t != "dev"]
        task = tags[0] if tags else sweep_dir.name
    preset = real[0].get("preset") if real else None
    return task if preset in (None, "paper") else f"{task}_{preset}"


def code_versions(jobs: list[Job]) -> str:
    """One line on the code the jobs ran (status.json's `code`): the commit when all
    agree, else each version with its jobs, so a table mixing versions says so."""
    ran = [j for j in _live(jobs) if j.status != "missing"]
    known = [j for j in ran if j.code.get("digest")]
    name = lambda c: ((c.get("git_commit") or "no git")[:10] + (" + uncommitted changes" if c.get("git_dirty") else "")
                      + f", sources {c['digest'][:10]}")
    groups: dict[str, list[Job]] = {}
    for j in known:
        groups.setdefault(j.code["digest"], []).append(j)
    unknown = f" {len(ran) - len(known)} job(s) have no code record (run before semkp recorded it)." \
        if len(known) < len(ran) else ""
    if not groups:
        return "Code: not recorded." + unknown
    if len(groups) == 1:
        return f"Code: every recorded job ran `{name(known[0].code)}`." + unknown
    lines = [f"**Code: the jobs ran {len(groups)} versions of the code**; compare across them with care:"]
    for js in groups.values():
        lines.append(f"- `{name(js[0].code)}`: jobs " + ", ".join(j.label for j in js))
    return "\n".join(lines) + ("\n\n" + unknown.strip() if unknown else "")


def _live(jobs: list[Job]) -> list[Job]:
    return [j for j in jobs if j.status != "superseded"]


def _focus(jobs: list[Job]) -> dict[str, list[Job]]:
    """Which tables the jobs make, each with the jobs it reads (never a superseded one)."""
    jobs = _live(jobs)
    tasks = {j.task for j in jobs} - {""}
    of_task = lambda t: [j for j in jobs if j.task == t] if t in tasks else jobs
    splits, augs = {j.get("split") for j in jobs}, {j.get("aug") for j in jobs}
    out: dict[str, list[Job]] = {}
    if "table_rmse" in tasks or any(j.get(CELL_KEY) for j in jobs):
        out["table_rmse"] = [j for j in jobs if j.get(CELL_KEY)]
    if "sampling_study" in tasks or (not tasks and len(splits) > 1 and splits & {"n200", "n100", "n50"}):
        out["sampling_study"] = of_task("sampling_study")
    if "ablation_aug" in tasks or (not out and len(augs) > 1):
        out["ablation_aug"] = of_task("ablation_aug")
    if "robustness" in tasks or any((j.dir / "robustness" / "robustness.json").is_file() for j in jobs):
        out["robustness"] = of_task("robustness")
    if "finetune_study" in tasks or any(finetune_cell(j) for j in jobs):
        out["finetune_study"] = [j for j in jobs if finetune_cell(j)]
    return out


def render(jobs: list[Job], sweep_dirs: list[Path], name: str) -> str:
    where = ", ".join(f"`{d}`" for d in sweep_dirs)
    parts = [f"# {name}\n",
             f"Sweep{'s' if len(sweep_dirs) > 1 else ''}: {where}; {len(jobs)} jobs: "
             + ", ".join(f"{sum(j.status == s for j in jobs)} {s}" for s in ("ok", "failed", "incomplete", "missing", "superseded")
                         if any(j.status == s for j in jobs)) + ".",
             "Loss curves: `loss_curves.png`.\n"]
    curve = sorted({str((j.config.get("data") or {}).get("test_curve")) for j in _live(jobs)
                    if j.curves.get("test_curve/loss")})
    if curve:
        n = ", ".join("every" if c == "-1" else c for c in curve)
        parts.append(f"Per-epoch test curve (`data.test_curve`): {n} test scans, evenly spread over "
                     "the test cohort, after each epoch (never used to pick a checkpoint).\n")
    parts.append(code_versions(jobs))
    focus = _focus(jobs)
    if "table_rmse" in focus:
        parts.append(table_rmse(focus["table_rmse"]))
        borrowed = sorted({j.sweep for j in focus["table_rmse"] if j.task != "table_rmse" and j.sweep})
        if borrowed:
            parts.append("Columns filled by the runs of " + ", ".join(f"`{b}`" for b in borrowed)
                         + " (same configuration as the table_rmse cell, task_name and tags aside); "
                         "the Jobs table names each job's sweep.")
    if "sampling_study" in focus:
        parts.append(table_sampling(focus["sampling_study"]))
    if "ablation_aug" in focus:
        parts.append(table_ablation(focus["ablation_aug"]))
    if "robustness" in focus:
        parts.append(table_robustness(focus["robustness"]))
    if "finetune_study" in focus:
        parts.append(table_finetune(focus["finetune_study"]))
    parts.append(table_jobs(jobs))
    return "\n\n".join(parts) + "\n"


def plotted_jobs(jobs: list[Job]) -> list[Job]:
    """The jobs of the figure: Table I's when several sweeps make one (a line per
    column), else every job."""
    focus = _focus(jobs)
    if len({j.sweep for j in jobs}) > 1 and "table_rmse" in focus:
        return focus["table_rmse"]
    return _live(jobs)


def _summary(jobs: list[Job]) -> dict:
    return {"jobs": [{"num": j.num, "sweep": j.sweep, "dir": str(j.dir), "overrides": j.overrides, "status": j.status,
                      "error": j.error, "seed": j.seed,
                      "choices": {k: j.get(k) for k in ("backbone", "aug", "split", "preset", CELL_KEY, "finetune_cell")
                                  if j.get(k)},
                      "final": j.final,
                      "curves": {k: {str(e): v for e, v in c.items()} for k, c in j.curves.items() if c}}
                     for j in jobs]}


def write_report(sweep_dirs: str | Path | list[str | Path], name: str | None = None,
                 experiments_dir: str | Path | None = "experiments") -> list[Path]:
    """Write the report of one multirun to SWEEP/report/, of several to
    PARENT/report_NAME/ (PARENT: the first one's parent), and (unless None) to
    EXPERIMENTS/NAME/; returns the files."""
    from semkp.io import atomic_path
    from semkp.viz import save_figure

    dirs = [Path(d) for d in (sweep_dirs if isinstance(sweep_dirs, (list, tuple)) else [sweep_dirs])]
    if not dirs:
        raise SemkpError("no multirun directory given", ".")
    jobs = read_sweeps(dirs)
    if name is None:
        if len(dirs) == 1:
            name = experiment_name(jobs, dirs[0])
        else:  # several: Table I's name when they make one, else the tasks joined
            tasks = {j.task for j in jobs} - {""}
            first = next((j for j in jobs if j.task == "table_rmse"), jobs[0])
            name = experiment_name([first], dirs[0]) if "table_rmse" in tasks else \
                "+".join(dict.fromkeys(experiment_name([j for j in jobs if j.sweep == d.name], d)
                                       for d in dirs))  # the same experiment's reruns: its name
    text = render(jobs, dirs, name)
    summary = json.dumps(_summary(jobs), indent=1)
    here = dirs[0] / "report" if len(dirs) == 1 else dirs[0].parent / f"report_{name}"
    outs = [here] + ([Path(experiments_dir) / name] if experiments_dir else [])
    written = []
    for out in outs:
        out.mkdir(parents=True, exist_ok=True)
        for fname, content in (("report.md", text), ("summary.json", summary)):
            with atomic_path(out / fname) as tmp:
                Path(tmp).write_text(content)
            written.append(out / fname)
        save_figure(loss_figure(plotted_jobs(jobs), name), out / "loss_curves.png")
        written.append(out / "loss_curves.png")
        finetune = _focus(jobs).get("finetune_study")
        if finetune:
            save_figure(finetune_figure(finetune, name), out / "finetune_rmse.png")
            written.append(out / "finetune_rmse.png")
    return written


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    usage = "usage: python -m semkp.report MULTIRUN_DIR [MULTIRUN_DIR ...] [name=NAME] [experiments=PATH|none]"
    opts = dict(a.split("=", 1) for a in argv if "=" in a)
    dirs = [a for a in argv if "=" not in a]
    if not dirs or set(opts) - {"name", "experiments"} or "-h" in argv or "--help" in argv:
        print(usage, file=sys.stderr)
        return 2
    exp = opts.get("experiments", "experiments")
    try:
        files = write_report(dirs, opts.get("name"), None if exp in ("", "none", "null") else exp)
    except SemkpError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    jobs = json.loads(files[1].read_text())["jobs"]
    bad = [j for j in jobs if j["status"] not in ("ok", "superseded")]
    for j in bad:
        label = f"{Path(j['dir']).parent.name}/{j['num']}" if len(dirs) > 1 else j["num"]
        print(f"job {label} {j['status'].upper()}: {' '.join(j['overrides'])}: {j['error']}", file=sys.stderr)
    redone = sum(j["status"] == "superseded" for j in jobs)
    print(f"report: {', '.join(str(d) for d in dict.fromkeys(f.parent for f in files))} ({len(jobs) - len(bad) - redone} of "
          f"{len(jobs) - redone} jobs ok" + (f"; {redone} failed job(s) superseded by reruns)" if redone else ")"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
