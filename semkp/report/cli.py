"""`python -m semkp.report`: the command line (main) and where a report is written
(write_report)."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from semkp.errors import SemkpError
from semkp.report.document import _focus, _summary, experiment_name, plotted_jobs, render
from semkp.report.figures import finetune_figure, loss_figure
from semkp.report.reading import read_sweeps, summary_of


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
    summaries = [s for d in dirs if (s := summary_of(d))]  # committed reports among the inputs
    if name is None and len(dirs) == len(summaries) == 1 and not any(j.task for j in jobs):
        name = summaries[0].parent.name  # a summary from before it kept task names: its report's
    tasks = {j.task for j in jobs} - {""}
    if name is None and "table_rmse" in tasks:
        # Table I's name when the jobs make one: several sweeps, or a committed Table I
        # report that holds the ablation's jobs beside its own
        name = experiment_name([next(j for j in jobs if j.task == "table_rmse")], dirs[0])
    if name is None:
        if len(dirs) == 1:
            name = experiment_name(jobs, dirs[0])
        else:  # several: the tasks joined
            name = "+".join(dict.fromkeys(experiment_name([j for j in jobs if j.sweep == d.name], d)
                                          for d in dirs))  # the same experiment's reruns: its name
    text = render(jobs, dirs, name)
    summary = json.dumps(_summary(jobs), indent=1)
    from_summary = bool(summaries)
    here = dirs[0] / "report" if len(dirs) == 1 and not from_summary else \
        (dirs[0] if dirs[0].is_dir() else dirs[0].parent).parent / f"report_{name}"
    # a report rebuilt from committed summaries goes to experiments/ alone (when given)
    outs = ([] if from_summary and experiments_dir else [here]) + \
        ([Path(experiments_dir) / name] if experiments_dir else [])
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
    usage = ("usage: python -m semkp.report MULTIRUN_DIR|REPORT_DIR|summary.json [...] [name=NAME] "
             "[experiments=PATH|none]")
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
