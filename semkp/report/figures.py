"""The report's figures (matplotlib, through semkp.viz): loss_curves.png and
finetune_rmse.png."""
from __future__ import annotations

import textwrap
from itertools import product

import numpy as np

from semkp.report.cells import _order, _select
from semkp.report.jobs import AUG_ORDER, BACKBONE_NAMES, CELL_KEY, CELL_ORDER, SPLIT_ORDER, Job, backbone_label
from semkp.report.tables import _finetune_curves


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
        # a variant's overrides make a long name: wrapped to the panel's width
        ax.set_title(textwrap.fill(backbone_label(b) + (": train dashed, test solid, validation dotted"
                     if has_test_curve else ": train dashed, validation solid"), 60), fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        # under the panel, not over the curves (8 augmentations fill the plot)
        ax.legend(fontsize=7, ncol=3, title=" / ".join(k.split("/")[-1] for k in keys), title_fontsize=7,
                  loc="upper center", bbox_to_anchor=(0.5, -0.14), frameon=False)
    fig.suptitle((title + "\n" if title else "") + "MSE per epoch; star: the whole test cohort "
                 "with the best checkpoint; band: min..max over seeds", fontsize=9)
    return fig
