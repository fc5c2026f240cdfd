"""Running the transfer benchmark: generate each factor's collection (cached like the
training data), score every checkpoint on it with every keypoint extraction it has.

    python -m semkp.transfer ckpt=A [ckpt=B ...] [label=a label=b] [scans=24]
        [factors=all|hip_height_up,far_side,...] [preset=default] [out=experiments/transfer]
        [n_jobs=2] [cache_dir=...] [randomized=randomized] [mirror=true] [shape_refine=0.001] [heat_fit=0]
        [missing_cameras=false]
    python -m semkp.transfer report=DIR      # re-render DIR's report from its raw/ alone

Writes OUT/transfer.json (every number), OUT/transfer.md (the tables), OUT/transfer.png
(ratio to the in-distribution collection, per factor) and OUT/raw/LABEL.npz (per scan and
keypoint errors, confidences and plausibilities, to re-analyse without rerunning). Each
checkpoint's scores are kept in OUT/raw, so a rerun with one more checkpoint scores
only that one. `shape_refine=` (m^2) decodes every checkpoint with the shape decoder's
joint refinement at that variance over its stored one, `heat_fit=` (m) with its heat fit
at that radius (0: off), `missing_cameras=false` without its missing-camera reading
(docs/shape.md).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from semkp import io
from semkp.errors import SemkpError
from semkp.transfer.collections import REFERENCE, Factor, collection_config, pick

#: A keypoint this far off (cm) counts as lost (the report's "> 10 cm" share).
FAR_CM = 10.0


def ensure_collections(factors: Sequence[Factor], preset: str, n: int, cache_dir=None,
                       n_jobs: int = 1, log: Callable = print,
                       randomized: str = "randomized") -> dict[str, Path]:
    """{factor name: folder of its test collection's preprocessed scans}, generated on
    first use into the synthetic cache. `randomized`: the preset the `randomized` factor
    draws from (a base other than the default wants the randomised preset of its own
    generator, e.g. `randomized_v4_neck40` for preset=v4, so that its scans keep the same
    annotation rules)."""
    from semkp.synthetic import ensure_synthetic
    from semkp.synthetic.config import load_preset
    presets: dict[str, dict] = {}

    def preset_dict(name: str) -> dict:
        name = randomized if name == "randomized" else name
        if name not in presets:
            presets[name] = load_preset(name).to_dict()
        return presets[name]

    out = {}
    for f in factors:
        g = collection_config(f, preset_dict(preset), preset_dict, n)
        root = ensure_synthetic(g, cache_dir, n_jobs=n_jobs, progress=False, log=log)
        out[f.name] = root / "test" / io.PREPROCESSED
    return out


def score_collection(predictor, folder: Path, seed: int = 0, radius: float = 0.03) -> dict:
    """Every scan of `folder` through the model as semkp.inference.evaluate scores it ->
    {errors: {method: (S, m) cm}, confidence (S, m), plausibility (S,) (the decoder's
    energy) or None, shape_d2 (S,) or None, placed (S, m) or None, scans [names]}."""
    from semkp.data import ScanDataset, find_scans
    from semkp.inference.evaluate import item_metrics, methods_of
    from semkp.inference import input_rows
    files = find_scans(folder)
    ds = ScanDataset(files, target=predictor.meta.get("target") or {}, schema=predictor.schema)
    methods = methods_of(predictor.decoder)
    rows = []
    for i in range(len(ds)):
        item = ds[i]
        sel = input_rows(item["points"].shape[0], item["name"], predictor.n_points,
                         predictor.min_points, seed, files[i])
        r = item_metrics(predictor, item, sel, radius)
        r["name"] = item["name"]
        rows.append(r)
    if not rows:
        raise SemkpError("no scans in the collection", folder)
    has = predictor.decoder is not None
    return {"errors": {m: np.stack([r["errors"][m] for r in rows]) for m in methods},
            "confidence": np.stack([r["confidence"] for r in rows]),
            "plausibility": np.array([r["plausibility"] for r in rows]) if has else None,
            "shape_d2": np.array([r["shape_d2"] for r in rows]) if has else None,
            "placed": np.stack([r["placed"] for r in rows]) if has else None,
            "scans": [r["name"] for r in rows]}


def summarize(scores: dict, names: Sequence[str]) -> dict:
    """One collection's numbers per method: rmse_cm, per_keypoint_cm {name: cm},
    far_share (keypoints > FAR_CM off), and scan_flags (semkp.inference.evaluate.scan_flags)."""
    from semkp.inference.evaluate import scan_flags
    out = {}
    for method, e in scores["errors"].items():
        out[method] = {
            "rmse_cm": float(np.sqrt(np.mean(e ** 2))),
            "per_keypoint_cm": {n: float(np.sqrt(np.mean(e[:, j] ** 2))) for j, n in enumerate(names)},
            "far_share": float((e > FAR_CM).mean()),
            "scan_flags": scan_flags(np.sqrt(np.mean(e ** 2, axis=1)), scores["confidence"],
                                     scores["plausibility"], shape_d2=scores["shape_d2"]),
        }
    return out


def raw_key(predictor, folders: dict[str, Path]) -> str:
    """What a checkpoint's raw scores were computed from, as one JSON string: the
    checkpoint file's sha256, each collection's data digest (its cache folder's name),
    the shape decoder's version (semkp.shape.decode.DECODER_VERSION) and, when on, the
    mirror averaging of the heats (semkp.models.mirror). A raw file
    whose key differs (another file under the same label, a preset that moved, a
    decoder that now decodes otherwise) is scored again rather than read back."""
    import hashlib
    from semkp.shape.decode import DECODER_VERSION
    sha = hashlib.sha256(Path(predictor.path).read_bytes()).hexdigest() if predictor.path else None
    key = {"checkpoint_sha256": sha, "decoder_version": DECODER_VERSION,
           "collections": {k: Path(v).parents[1].name for k, v in sorted(folders.items())}}
    if predictor.mirror:  # absent when off: the raws scored before the mirror keep their key
        key["mirror"] = True
    refine = getattr(predictor, "shape_refine", None)
    if refine:  # absent when off, likewise (a command's shape_refine= decodes otherwise)
        key["shape_refine"] = float(refine)
    fit = getattr(predictor, "heat_fit", None)
    if fit:  # absent when off, likewise
        key["heat_fit"] = float(fit)
    if getattr(predictor, "missing_cameras", None):  # absent without the reading, likewise
        key["missing_cameras"] = True
    return json.dumps(key, sort_keys=True)


def _save_raw(path: Path, per_factor: dict, key: str) -> None:
    arrays = {"__key__": np.array(key)}
    for fname, s in per_factor.items():
        for m, e in s["errors"].items():
            arrays[f"{fname}__errors__{m}"] = e
        arrays[f"{fname}__confidence"] = s["confidence"]
        if s["plausibility"] is not None:
            arrays[f"{fname}__plausibility"] = s["plausibility"]
            arrays[f"{fname}__shape_d2"] = s["shape_d2"]
            arrays[f"{fname}__placed"] = s["placed"]
    path.parent.mkdir(parents=True, exist_ok=True)
    with io.atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)


def _load_raw(path: Path, factors: Sequence[Factor], key: str | None) -> dict | None:
    """The raw scores in `path`, or None when they must be computed (no file, another
    key: raw_key, a factor missing). A file written before raws were keyed has no key
    (nor shape_d2, nor the energy as its plausibility), so it is scored again too.
    key None: any keyed file (re-rendering a finished report, `rerender`)."""
    if not path.is_file():
        return None
    z = np.load(path)
    if "__key__" not in z.files or (key is not None and str(z["__key__"]) != key):
        return None
    out = {}
    for f in factors:
        errs = {k.split("__")[2]: z[k] for k in z.files if k.startswith(f"{f.name}__errors__")}
        if not errs:
            return None
        pl, d2 = f"{f.name}__plausibility", f"{f.name}__shape_d2"
        has = pl in z.files
        out[f.name] = {"errors": errs, "confidence": z[f"{f.name}__confidence"],
                       "plausibility": z[pl] if has else None,
                       "shape_d2": z[d2] if has else None,
                       "placed": z[f"{f.name}__placed"] if has else None}
    return out


def run(ckpts: Sequence[str], labels: Sequence[str] | None = None, factors="all",
        n: int = 24, preset: str = "default", out: str | Path = "experiments/transfer",
        cache_dir=None, n_jobs: int = 1, seed: int = 0, device: str = "cpu",
        log: Callable = print, randomized: str = "randomized", mirror: bool = True,
        shape_refine: float | None = None, heat_fit: float | None = None,
        missing_cameras: bool | None = None) -> dict:
    """Score every checkpoint on every factor's collection; write the outputs of the
    module docstring and return transfer.json's dict. `mirror`: heats averaged with the
    mirrored scan's (semkp.models.mirror; False: the single pass). `shape_refine`: the
    shape decoder's joint refinement (m^2) over each checkpoint's stored value; None
    keeps it (Predictor.set_shape_refine); `heat_fit` (m) likewise, for its heat fit;
    `missing_cameras` (bool) likewise, for its missing-camera reading."""
    from semkp.inference import load_model
    from semkp.transfer.report import write_report
    if not ckpts:
        raise SemkpError("transfer needs at least one ckpt=PATH")
    labels = list(labels or [])
    if labels and len(labels) != len(ckpts):
        raise SemkpError(f"transfer: {len(labels)} label(s) for {len(ckpts)} checkpoint(s)")
    labels = labels or [Path(str(c)).stem if str(c) != "pretrained" else "pretrained" for c in ckpts]
    if len(set(labels)) != len(labels):
        raise SemkpError(f"transfer: labels must differ, got {labels}")
    if int(n) < 1:
        raise SemkpError(f"transfer: scans={n}, expected >= 1")
    chosen = pick(factors)
    out = Path(out)
    log(f"transfer: {len(chosen)} collections of {n} scans ({preset} preset as the base)")
    folders = ensure_collections(chosen, preset, int(n), cache_dir, n_jobs, log, randomized)
    results = {"preset": preset, "randomized_preset": randomized, "scans_per_collection": int(n),
               "mirror": bool(mirror),
               "factors": [{"name": f.name, "group": f.group, "what": f.what} for f in chosen],
               "checkpoints": [], "scores": {}}
    raw_all = {}
    for ckpt, label in zip(ckpts, labels):
        predictor = load_model(ckpt, device, mirror=mirror)
        predictor.set_decoder_overrides(shape_refine, heat_fit, missing_cameras)
        raw_path = out / "raw" / f"{label}.npz"
        key = raw_key(predictor, {f.name: folders[f.name] for f in chosen})
        raw = _load_raw(raw_path, chosen, key)
        if raw is None:
            raw = {}
            for f in chosen:
                log(f"transfer: {label} on {f.name}")
                raw[f.name] = score_collection(predictor, folders[f.name], seed)
            _save_raw(raw_path, raw, key)
        results["checkpoints"].append({"label": label, "checkpoint": _shown_path(predictor.path),
                                       "backbone": predictor.meta["backbone"].get("_target_"),
                                       "has_shape_model": predictor.decoder is not None,
                                       "shape_decoder_fit": predictor.meta.get("shape_decoder_fit"),
                                       "shape_refine_m2": predictor.shape_refine,
                                       "heat_fit_m": predictor.heat_fit,
                                       "heat_fit_peak": predictor.heat_fit_peak,
                                       "heat_fit_share": predictor.heat_fit_share,
                                       "missing_cameras": predictor.missing_cameras})
        results["scores"][label] = collection_scores(raw, chosen, list(predictor.schema.names))
        raw_all[label] = raw
    add_pooled(results, raw_all, chosen)
    write_report(results, out)
    return results


def collection_scores(raw: dict, factors: Sequence[Factor], names: Sequence[str]) -> dict:
    """One checkpoint's raw scores -> {factor: {method: summarize's numbers + ratio}},
    and, where it has a shape decoder, {factor: {"shape": {"vs_refined": the paired
    difference shape - refined (semkp.transfer.paired)}}}."""
    from semkp.transfer.paired import paired_difference
    per = {f.name: summarize(raw[f.name], names) for f in factors}
    ref = per[REFERENCE]
    for fname, d in per.items():
        for method, s in d.items():
            s["ratio"] = s["rmse_cm"] / ref[method]["rmse_cm"]
        errs = raw[fname]["errors"]
        if "shape" in errs and "refined" in errs:
            d["shape"]["vs_refined"] = paired_difference(errs["refined"], errs["shape"])
    return per


def add_pooled(results: dict, raw_all: dict, factors: Sequence[Factor]) -> None:
    """The numbers pooled over collections, into `results`: the scan flags over the
    out-of-distribution collections at 10 and 8 cm, and per checkpoint with a shape
    decoder the tally of its paired differences against refined there."""
    from semkp.transfer.paired import tally
    results["union_flags"] = union_flags(raw_all, factors)
    # at 10 cm a checkpoint has a handful of bad scans of ~500; 8 cm has several times
    # as many, so the two AUROCs together say how much one scan moves the first
    results["union_flags_8cm"] = union_flags(raw_all, factors, limit_cm=8.0)
    results["decoder_vs_refined"] = {}
    for label, per in results["scores"].items():
        rows = [per[f.name]["shape"]["vs_refined"] for f in factors
                if f.name != REFERENCE and "vs_refined" in per[f.name].get("shape", {})]
        if rows:
            results["decoder_vs_refined"][label] = tally(rows)


def rerender(out: str | Path, log: Callable = print) -> dict:
    """Rebuild OUT's report from its transfer.json and raw/ alone, with no checkpoint
    or collection at hand: every number derived from the per-scan errors is computed
    again (after a change to the report, say). The raw files are those the run that
    wrote transfer.json left beside it."""
    from semkp.transfer.report import write_report
    out = Path(out)
    path = out / "transfer.json"
    if not path.is_file():
        raise SemkpError(f"transfer: {path}: no transfer.json to re-render")
    try:
        results = json.loads(path.read_text())
        chosen = pick(",".join(f["name"] for f in results["factors"] if f["name"] != REFERENCE))
        labels = [c["label"] for c in results["checkpoints"]]
    except (ValueError, KeyError, TypeError) as e:
        raise SemkpError(f"transfer: {path}: not a transfer report ({e})") from None
    raw_all = {}
    for label in labels:
        raw = _load_raw(out / "raw" / f"{label}.npz", chosen, None)
        if raw is None:
            raise SemkpError(f"transfer: {out / 'raw' / (label + '.npz')}: missing, unkeyed or "
                             "lacking a collection of transfer.json")
        names = list(results["scores"][label][REFERENCE]["refined"]["per_keypoint_cm"])
        results["scores"][label] = collection_scores(raw, chosen, names)
        raw_all[label] = raw
    add_pooled(results, raw_all, chosen)
    write_report(results, out)
    log(f"transfer: re-rendered {out}/transfer.md from {len(labels)} raw file(s)")
    return results


def _shown_path(path: Path) -> str:
    """A checkpoint's path as the report shows it: `pretrained` for the bundled model,
    relative to the working folder when inside it, else its run folder and file name (no
    machine's absolute path in a committed report)."""
    from semkp import pretrained
    if pretrained.is_bundled(path):
        return "pretrained"
    path = Path(path).resolve()
    try:
        return str(path.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(Path(*path.parts[-3:]))


def union_flags(raw_all: dict, factors: Sequence[Factor], limit_cm: float | None = None) -> dict:
    """Per checkpoint, the scan flags (semkp.inference.evaluate.scan_flags) pooled over every
    out-of-distribution collection (all but the reference), with the scans' RMSE by
    the default extraction (shape where there is one, else refined)."""
    from semkp.inference.evaluate import BAD_SCAN_CM, scan_flags
    limit_cm = BAD_SCAN_CM if limit_cm is None else limit_cm
    out = {}
    for label, raw in raw_all.items():
        ood = [raw[f.name] for f in factors if f.name != REFERENCE]
        if not ood:
            continue
        method = "shape" if "shape" in ood[0]["errors"] else "refined"
        e = np.concatenate([s["errors"][method] for s in ood])
        conf = np.concatenate([s["confidence"] for s in ood])
        has = ood[0]["plausibility"] is not None
        pl = np.concatenate([s["plausibility"] for s in ood]) if has else None
        d2 = np.concatenate([s["shape_d2"] for s in ood]) if has else None
        out[label] = {"method": method, **scan_flags(np.sqrt(np.mean(e ** 2, axis=1)), conf, pl,
                                                     limit_cm, shape_d2=d2)}
    return out


def parse_args(argv: Sequence[str]) -> dict:
    """key=value arguments; ckpt= and label= may repeat."""
    known = {"ckpt", "label", "scans", "factors", "preset", "out", "n_jobs", "cache_dir", "seed", "device",
             "randomized", "mirror", "report", "shape_refine", "heat_fit",
             "missing_cameras"}
    opts: dict = {"ckpt": [], "label": []}
    for a in argv:
        if "=" not in a:
            raise SemkpError(f"transfer: argument '{a}' is not key=value")
        k, v = a.split("=", 1)
        if k not in known:
            raise SemkpError(f"transfer: unknown argument {k}; expected one of {', '.join(sorted(known))}")
        if k in ("ckpt", "label"):
            opts[k].append(v)
        else:
            opts[k] = v
    return opts


def _bool(value: str, key: str) -> bool:
    from semkp.cli import parse_bool
    try:
        return parse_bool(value)
    except ValueError:
        raise SemkpError(f"transfer: {key}={value}: expected true or false") from None


def main(argv: Sequence[str]) -> int:
    err = lambda s: print(s, file=sys.stderr)
    try:
        o = parse_args(argv)
        if "report" in o:
            if o["ckpt"] or set(o) - {"ckpt", "label", "report"} or o["label"]:
                raise SemkpError("transfer: report=DIR re-renders a finished run and takes no other argument")
            rerender(o["report"], log=err)
            return 0
        res = run(o["ckpt"], o["label"], o.get("factors", "all"), int(o.get("scans", 24)),
                  o.get("preset", "default"), o.get("out", "experiments/transfer"),
                  o.get("cache_dir"), int(o.get("n_jobs", 1)), int(o.get("seed", 0)),
                  o.get("device", "cpu"), log=err, randomized=o.get("randomized", "randomized"),
                  mirror=_bool(o.get("mirror", "true"), "mirror"), shape_refine=o.get("shape_refine"),
                  heat_fit=o.get("heat_fit"), missing_cameras=o.get("missing_cameras"))
    except SemkpError as e:
        err(f"error: {e}")
        return 1
    print(f"transfer: {len(res['checkpoints'])} checkpoint(s) x {len(res['factors'])} collections; "
          f"report in {o.get('out', 'experiments/transfer')}/transfer.md")
    return 0
