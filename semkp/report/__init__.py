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
- `summary.json`: the same numbers for scripts, and enough of each job (its choices,
  kept config, metrics, curves, fault rows) to rebuild the tables without the run folder.

A DIR may also be a committed report (`experiments/NAME/`, or its `summary.json`): its
jobs join the others as if their folders were still there, so seeds or cells run in a
later session merge with runs whose folders are gone. Such a report is written to
experiments/NAME/ alone.

Each table whose cells hold several seeds is followed by the differences the paper's
claims rest on (augmentation against none, 150 epochs against 50, 50 scans against
200), each with Welch's t-test over the seeds (`compare.py`).

A cell pools the seeds of one config. Jobs that set a value the others do not (a dotted
override such as `aug.calibration.rotation_sigma=0.003`, or `sampling.equal_steps=true`
in one of two sweeps) get rows of their own, named "KPConv [that override]"
(`split_variants`); only `data.test_curve`, which changes what is logged, pools.

Several seeds per cell are shown as mean +- sd (n) and a shaded band (min..max). A cell
whose jobs all failed reads FAILED, one never started MISSING: never a silent gap.
NAME is the experiment's `task_name` (ablation_aug, table_rmse, sampling_study), with
`_<preset>` appended unless the preset is `paper` (so the cpu and paper runs do not
overwrite each other).

Several DIRs make one report (written to DIR1/../report_NAME/): seeds or cells added
later in another multirun, or Table I from an ablation_aug sweep (its aug=none and
aug=all jobs are table_rmse's none_50 and all_50 runs) plus a table_rmse sweep of the
150-epoch columns alone (`experiment/table_rmse_cell=all_150,none_150`).

Where the code is (semkp/report/):

- `jobs.py`: `Job` (one job folder: its overrides, choices, config, status, metrics) and
  the choice keys and orders shared by everything (BACKBONE_NAMES, AUG_ORDER, CELL_KEY, ...);
- `reading.py`: finding and reading the jobs of a multirun folder (configs, metrics.csv or
  TensorBoard events, status.json, multirun.yaml's jobs never started), several as one
  (`read_sweep`, `read_sweeps`, `derive_cell`, `split_variants`);
- `compare.py`: the difference of two cells against the seed spread (`difference`,
  Welch's t-test) and its table (`table_differences`);
- `cells.py`: a table cell's number (`cell_text`: mean ± sd, FAILED / MISSING) and picking
  and ordering a cell's jobs;
- `tables.py`: the markdown tables (`table_rmse`, `table_sampling`, `table_ablation`,
  `table_robustness`, `table_finetune`, `table_jobs`) and the paper's numbers beside them;
- `figures.py`: the plots (`loss_figure`: loss_curves.png, `finetune_figure`: finetune_rmse.png);
- `document.py`: report.md and summary.json from the jobs (`render`, which tables a sweep
  makes, the code versions the jobs ran, the report's name);
- `cli.py`: `write_report` (where the files go) and `main` (the command line);
  `__main__.py` runs it.
"""
from semkp.report.cells import _epochs, _order, _select, _stat, cell_text
from semkp.report.cli import main, write_report
from semkp.report.document import _focus, _live, _summary, code_versions, experiment_name, plotted_jobs, render
from semkp.report.figures import _line_key, finetune_figure, loss_figure
from semkp.report.jobs import AUG_ORDER, BACKBONE_NAMES, CELL_KEY, CELL_ORDER, CURVES, SPLIT_ORDER, Job, backbone_label
from semkp.report.reading import (_epochs_of, _error_line, _expected_overrides, _float, _read_yaml, derive_cell,
                                  read_csv_metrics, read_job, read_robustness_rows, read_sweep, read_sweeps, read_tensorboard,
                                  split_variants)
from semkp.report.tables import (PAPER_HEAT_DROP, PAPER_TABLE_I, PAPER_TABLE_II, _finetune_curves,
                                 _shared_overrides, annotations_matched, finetune_cell, table_ablation, table_finetune,
                                 table_jobs, table_rmse, table_robustness, table_sampling)

__all__ = [
    "AUG_ORDER", "BACKBONE_NAMES", "CELL_KEY", "CELL_ORDER", "CURVES", "PAPER_HEAT_DROP", "PAPER_TABLE_I",
    "PAPER_TABLE_II", "SPLIT_ORDER", "Job", "annotations_matched", "backbone_label", "cell_text", "code_versions", "derive_cell",
    "experiment_name", "finetune_cell", "finetune_figure", "loss_figure", "main", "plotted_jobs", "read_csv_metrics",
    "read_job", "read_sweep", "read_sweeps", "read_tensorboard", "render", "table_ablation", "table_finetune",
    "split_variants", "table_jobs", "table_rmse", "table_robustness", "table_sampling", "write_report",
]
