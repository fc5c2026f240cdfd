"""The markdown tables of report.md, one per kind of sweep: Table I (table_rmse),
Table II (sampling_study), the ablation (aug), robustness, fine-tuning, and every job."""
from __future__ import annotations

import numpy as np

from semkp.report.cells import _epochs, _order, _select, cell_text
from semkp.report.jobs import AUG_ORDER, BACKBONE_NAMES, CELL_KEY, CELL_ORDER, SPLIT_ORDER, Job, backbone_base, backbone_label

#: The paper's numbers (Falque et al. 2023, real cattle), keyed as the report's cells.
PAPER_TABLE_I = {  # keypoint RMSE, cm
    "pointnet2": {"none_50": 7.02, "all_50": 5.76, "all_150": 5.60},
    "kpconv": {"none_50": 7.15, "all_50": 6.41, "all_150": 5.98},
}
PAPER_TABLE_II = {  # test MSE x 10^-3, (with, without) augmentation
    "pointnet2": {"n200": (0.90, 1.01), "n100": (0.88, 1.31), "n50": (0.94, 1.41)},
    "kpconv": {"n200": (1.12, 1.32), "n100": (1.17, 1.50), "n50": (1.13, 1.76)},
}
#: The paper's example (Sec. IV): with camera dropout in training, the peak heat of a
#: keypoint whose cameras are missing falls from 0.79 to 0.45.
PAPER_HEAT_DROP = (0.79, 0.45)


def table_rmse(jobs: list[Job]) -> str:
    cells = _order({j.get(CELL_KEY) for j in jobs}, CELL_ORDER)
    backbones = _order({j.get("backbone") for j in jobs}, list(BACKBONE_NAMES))
    label = lambda c: ("no augmentation" if c.startswith("none") else "augmentation") + \
        f", {_epochs(_select(jobs, **{CELL_KEY: c}))} epochs"
    head = "| backbone | " + " | ".join(label(c) for c in cells) + " |"
    rows = [head, "|---" * (len(cells) + 1) + "|"]
    for b in backbones:
        rows.append(f"| {backbone_label(b)} | " + " | ".join(
            cell_text(_select(jobs, backbone=b, **{CELL_KEY: c}), "test/kp_rmse") for c in cells) + " |")
    for b in dict.fromkeys(map(backbone_base, backbones)):   # once per backbone, variants or not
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
        rows.append(f"| {backbone_label(b)} | " + " | ".join(
            cell_text(_select(jobs, backbone=b, split=s, aug="all"), "test/loss", 1e3)
            + " / " + cell_text(_select(jobs, backbone=b, split=s, aug="none"), "test/loss", 1e3)
            for s in splits) + " |")
    for b in dict.fromkeys(map(backbone_base, backbones)):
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
        rows = [f"**{backbone_label(b)}**\n", "| aug | " + " | ".join(c[2] for c in cols) + " |",
                "|---" * (len(cols) + 1) + "|"]
        for a in augs:
            sel = _select(jobs, backbone=b, aug=a)
            rows.append(f"| {a} | " + " | ".join(cell_text(sel, k, s) for k, s, _ in cols) + " |")
        out.append("\n".join(rows))
    return "\n\n".join(out)


def table_robustness(jobs: list[Job]) -> str:
    """Per backbone: each fault's affected RMSE (x its clean RMSE), flagged share and
    AUROC per aug (mean over a cell's seeds), then the paper's heat claim."""
    backbones = _order({j.get("backbone") for j in jobs}, list(BACKBONE_NAMES))
    augs = _order({j.get("aug") for j in jobs}, AUG_ORDER)
    rows_of = {j.label: j.robustness for j in jobs if j.status == "ok"}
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
            out.append(f"**{backbone_label(b)}**: no robustness results (RUN/robustness/"
                       "robustness.json) in its jobs.")
            continue
        lines = [f"**{backbone_label(b)}**\n", "| fault | severity | " + " | ".join(augs) + " |",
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
                 f"{PAPER_HEAT_DROP[1]}. Here ({backbone_label(b)}, drop_keypoint, the "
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
