"""report.md and summary.json from the jobs: the report's name, which tables the jobs
make, the code they ran, the jobs the figure plots."""
from __future__ import annotations

from pathlib import Path

from semkp.report.cells import _order
from semkp.report.compare import SAMPLING_PAIRS, TABLE_I_PAIRS, ablation_pairs, table_differences
from semkp.report.jobs import AUG_ORDER, CELL_KEY, Job
from semkp.report.reading import _epochs_of
from semkp.report.tables import (finetune_cell, table_ablation, table_finetune, table_jobs, table_robustness,
                                 table_rmse, table_sampling)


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
    if "robustness" in tasks or any(j.robustness for j in jobs):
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
        parts.append(table_differences(focus["table_rmse"], TABLE_I_PAIRS, "test/kp_rmse", unit="cm"))
    if "sampling_study" in focus:
        parts.append(table_sampling(focus["sampling_study"]))
        parts.append(table_differences(focus["sampling_study"], SAMPLING_PAIRS, "test/loss", 1e3, "x 10^-3"))
    if "ablation_aug" in focus:
        parts.append(table_ablation(focus["ablation_aug"]))
        augs = _order({j.get("aug") for j in focus["ablation_aug"]} - {None}, AUG_ORDER)
        parts.append(table_differences(focus["ablation_aug"], ablation_pairs(augs), "test/kp_rmse", unit="cm"))
    if "robustness" in focus:
        parts.append(table_robustness(focus["robustness"]))
    if "finetune_study" in focus:
        parts.append(table_finetune(focus["finetune_study"]))
    parts.append(table_jobs(jobs))
    return "\n\n".join(p for p in parts if p) + "\n"


def plotted_jobs(jobs: list[Job]) -> list[Job]:
    """The jobs of the figure: Table I's when several sweeps make one (a line per
    column), else every job."""
    focus = _focus(jobs)
    if len({j.sweep for j in jobs}) > 1 and "table_rmse" in focus:
        return focus["table_rmse"]
    return _live(jobs)


def _kept_config(job: Job) -> dict:
    """The part of a job's config the tables read (task, seed, epochs as run, the sweep's
    epoch lengths, the split's size, the test curve), resolved: enough for semkp.report
    to rebuild its tables from summary.json when the run folder is gone."""
    c = job.config
    kept = {"task_name": c.get("task_name"), "seed": c.get("seed"), "tags": c.get("tags"),
            "trainer": {"max_epochs": _epochs_of(job)}, "sweep_epochs": c.get("sweep_epochs"),
            "split": {"n_train": (c.get("split") or {}).get("n_train")},
            "data": {"test_curve": (c.get("data") or {}).get("test_curve")},
            "finetune_cell": c.get("finetune_cell")}
    return {k: v for k, v in kept.items() if v is not None}


def _summary(jobs: list[Job]) -> dict:
    return {"jobs": [{"num": j.num, "sweep": j.sweep, "dir": str(j.dir), "overrides": j.overrides, "status": j.status,
                      "error": j.error, "seed": j.seed, "config": _kept_config(j), "code": j.code,
                      "choices": {k: j.get(k) for k in ("backbone", "aug", "split", "preset", CELL_KEY, "finetune_cell")
                                  if j.get(k)},
                      "final": j.final,
                      "curves": {k: {str(e): v for e, v in c.items()} for k, c in j.curves.items() if c},
                      # the fault rows too: a committed summary keeps them when the run is gone
                      **({"robustness": list(j.robustness.values())} if j.robustness else {})}
                     for j in jobs]}
