"""The transfer benchmark's report: transfer.json, transfer.md and transfer.png.

Per checkpoint and extraction: each collection's RMSE, its ratio to the in-distribution
collection (the transfer contract: a ratio above 1.3 is a factor the model does not
hold on), the share of keypoints more than 10 cm off, and per-keypoint RMSE.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from semkp import io

#: A factor whose ratio exceeds this is one the model does not hold on.
HOLD_RATIO = 1.3


def _f(v, d=2) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{d}f}"


def markdown(res: dict) -> str:
    from semkp.inference.evaluate import scan_flags_line
    factors = res["factors"]
    out = ["# Transfer benchmark", "",
           f"{len(factors)} test collections of {res['scans_per_collection']} scans each, every one "
           f"moving one factor (a `compound` one several) beyond the `{res['preset']}` generator's training "
           "range (semkp/transfer/collections.py); the same animals in every collection but `randomized` "
           "(a coupled walk draws their neck, yaw and offsets otherwise). Ratio: RMSE over "
           f"the in-distribution collection's; **bold** above {HOLD_RATIO}. `> 10 cm`: share of "
           "keypoints more than 10 cm off. Heats: "
           + ("averaged with the mirrored scan's (semkp.models.mirror)." if res.get("mirror")
              else "the single pass (mirror=false)."), ""]
    out += ["| factor | group | what |", "|---|---|---|"]
    out += [f"| {f['name']} | {f['group']} | {f['what']} |" for f in factors]
    for ck in res["checkpoints"]:
        label = ck["label"]
        per = res["scores"][label]
        methods = list(next(iter(per.values())).keys())
        out += ["", f"## {label}", "", f"`{ck['checkpoint']}` ({ck['backbone']}); shape model: "
                + ("yes" if ck["has_shape_model"] else "no") + _fit_line(ck.get("shape_decoder_fit"))
                + _refine_line(ck), ""]
        head = ["factor"] + [f"{m} {c}" for m in methods for c in ("RMSE cm", "ratio", "> 10 cm")]
        out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for f in factors:
            cells = [f["name"]]
            for m in methods:
                s = per[f["name"]][m]
                r = _f(s["ratio"])
                cells += [_f(s["rmse_cm"]), f"**{r}**" if s["ratio"] > HOLD_RATIO else r,
                          f"{100 * s['far_share']:.1f} %"]
            out.append("| " + " | ".join(cells) + " |")
        worst = max((per[f["name"]][methods[-1]]["ratio"], f["name"]) for f in factors)
        out += ["", f"Largest ratio by `{methods[-1]}`: {worst[0]:.2f} ({worst[1]})."]
        best_m = methods[-1]
        names = list(per[factors[0]["name"]][best_m]["per_keypoint_cm"])
        out += ["", f"Per-keypoint RMSE (cm) by `{best_m}`:", "",
                "| factor | " + " | ".join(names) + " |", "|" + "---|" * (len(names) + 1)]
        for f in factors:
            pk = per[f["name"]][best_m]["per_keypoint_cm"]
            out.append(f"| {f['name']} | " + " | ".join(_f(pk[n], 1) for n in names) + " |")
        for key in ("union_flags", "union_flags_8cm"):
            flags = res.get(key, {}).get(label)
            if flags:
                out += ["", scan_flags_line(flags, f" (by `{flags['method']}`) over the "
                                                   "out-of-distribution collections")]
    out += paired_section(res)
    out.append("")
    return "\n".join(out)


def paired_section(res: dict) -> list[str]:
    """The shape decoder against refined per collection, paired over the same scans
    (semkp.transfer.paired): shape - refined RMSE and its 95 % bootstrap interval; a
    collection counts for one extraction only when the interval excludes zero."""
    labels = [ck["label"] for ck in res["checkpoints"]
              if "vs_refined" in res["scores"][ck["label"]][res["factors"][0]["name"]].get("shape", {})]
    if not labels:
        return []
    out = ["", "## The shape decoder against refined, paired", "",
           f"shape - refined RMSE (cm) over the same {res['scans_per_collection']} scans, with the "
           "95 % interval of a bootstrap over scans. *better* / *worse*: the interval excludes 0; "
           "otherwise the collection is too small to tell the two apart.", "",
           "| factor | " + " | ".join(labels) + " |", "|" + "---|" * (len(labels) + 1)]
    for f in res["factors"]:
        cells = []
        for label in labels:
            d = res["scores"][label][f["name"]]["shape"]["vs_refined"]
            word = "" if d["verdict"] == "unresolved" else f" *{d['verdict']}*"
            cells.append(f"{d['diff_cm']:+.2f} [{d['low_cm']:+.2f}, {d['high_cm']:+.2f}]{word}")
        out.append(f"| {f['name']} | " + " | ".join(cells) + " |")
    out.append("")
    for label in labels:
        t = res.get("decoder_vs_refined", {}).get(label)
        if t:
            n = t["better"] + t["worse"] + t["unresolved"]
            out.append(f"- {label}, over the {n} out-of-distribution collections: lower point estimate "
                       f"on {t['lower_point_estimate']}; better on {t['better']}, worse on {t['worse']}, "
                       f"unresolved on {t['unresolved']}; mean difference {t['mean_diff_cm']:+.3f} cm.")
    return out


def _refine_line(ck: dict) -> str:
    """The joint refinement the decoder ran with, where it differs from the fit's (a
    command's shape_refine=) or the fit does not say."""
    out = ""
    used = ck.get("shape_refine_m2")
    fitted = (ck.get("shape_decoder_fit") or {}).get("shape_refine")
    if used and used != fitted:
        out += f"; decoded with shape_refine {used:g} m^2 (shape_refine=)"
    radius = ck.get("heat_fit_m")
    if radius is not None and radius != ((ck.get("shape_decoder_fit") or {}).get("heat_fit") or 0.0):
        out += f"; decoded with heat_fit {radius:g} m (heat_fit=)"
    return out


def _fit_line(fit) -> str:
    if not fit:
        return ""
    refine = f", shape_refine {fit['shape_refine']:g} m^2" if fit.get("shape_refine") else ""
    refine += f", heat_fit {fit['heat_fit']:g} m" if fit.get("heat_fit") else ""
    return (f" (weight {fit.get('weight')}, missing heat {_f(fit.get('missing_heat'), 3)}{refine}, "
            f"chosen on {fit.get('n_val_scans')} validation scans)")


def figure(res: dict):
    """Ratio to the in-distribution collection per factor (bars), per checkpoint and
    extraction; the 1.3 line."""
    from semkp.viz import plt
    factors = [f["name"] for f in res["factors"]]
    # one colour per checkpoint, the extraction by its shade (argmax light, shape full):
    # with several checkpoints a colour per bar would repeat
    shade = {"argmax": 0.35, "refined": 0.65, "shape": 1.0}
    series = []
    for c, ck in enumerate(res["checkpoints"]):
        per = res["scores"][ck["label"]]
        for m in per[factors[0]]:
            series.append((f"{ck['label']} / {m}", [per[f][m]["ratio"] for f in factors],
                           f"C{c % 10}", shade.get(m, 1.0)))
    # the legend goes below the axes: with several checkpoints it would cover the bars;
    # as many columns as its longest label lets fit across the figure (~0.055 in a
    # character at font size 7, plus the swatch), so none is cut at the edge
    width_in = max(8, 0.55 * len(factors) + 3)
    longest = max((len(s[0]) for s in series), default=1)
    ncol = max(1, min(4, len(series), int(width_in // (0.055 * longest + 0.45))))
    rows = -(-len(series) // ncol)
    fig, ax = plt.subplots(figsize=(width_in, 4.8 + 0.18 * rows), layout="constrained")
    width = 0.8 / max(1, len(series))
    x = np.arange(len(factors))
    for i, (name, vals, colour, alpha) in enumerate(series):
        ax.bar(x + (i - (len(series) - 1) / 2) * width, vals, width, label=name,
               color=colour, alpha=alpha)
    ax.axhline(HOLD_RATIO, color="k", ls="--", lw=1)
    ax.axhline(1.0, color="grey", lw=0.8)
    ax.set_xticks(x)
    ax.set_xticklabels(factors, rotation=55, ha="right", fontsize=8)
    ax.set_ylabel("RMSE / in-distribution RMSE")
    ax.set_title(f"Transfer: {res['scans_per_collection']} scans per collection "
                 f"(dashed: {HOLD_RATIO})")
    fig.legend(fontsize=7, ncol=ncol, loc="outside lower center")
    return fig


def write_report(res: dict, out: Path) -> None:
    """transfer.json, transfer.md, transfer.png into `out`, each atomically."""
    from semkp.viz import figure_png
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    png = figure_png(figure(res), dpi=100)
    with io.atomic_path(out / "transfer.json") as t:
        t.write_text(json.dumps(res, indent=2, default=float) + "\n")
    with io.atomic_path(out / "transfer.md") as t:
        t.write_text(markdown(res))
    with io.atomic_path(out / "transfer.png") as t:
        t.write_bytes(png)
