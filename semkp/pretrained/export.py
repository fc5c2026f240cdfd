"""`python -m semkp.pretrained.export run=RUN_DIR`: a finished training run -> the bundled model.

    python -m semkp.pretrained.export run=logs/pretrained/2026-12-20_10-00-00
    python -m semkp.pretrained.export run=RUN ckpt=RUN/checkpoints/epoch_031.ckpt out=DIR tiny=false

Reads from RUN_DIR (a run of semkp.train that ended with status ok):
    checkpoints/epoch_*.ckpt   the best checkpoint by val/kp_rmse (the one the run tested;
                               with several, the one last.ckpt's ModelCheckpoint names)
    status.json                its test metrics (the synthetic test collection) and the
                               code version the run recorded (git commit, source digest)
    config.yaml                the run's config: the data set's digest (the synthetic
                               generator config's, = its cache folder name) and provenance

Writes to `out` (default: this package folder, semkp/pretrained/):
    model.pt          network weights (float32) and the checkpoint's meta, in the bundle
                      format of semkp/pretrained/__init__.py (weights_only-loadable)
    provenance.json   config, code, data-set digest, test metrics, source checkpoint, the
                      run folder (relative to the repository, never an absolute path:
                      `portable`), the file's sha256, and (tiny=true, the default) the bundled model's
                      metrics on the tiny synthetic preset's test cohort, which a slow
                      test reproduces

Both files are written to temp names and renamed only when both are complete and the
weights have been loaded back through semkp.inference.load_model; bad input is one line
naming the file and the problem (exit status 1).
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import io as _io
import json
import sys
import tempfile
from pathlib import Path

import torch

from semkp import io
from semkp.errors import SemkpError
from semkp.pretrained import FORMAT, FORMAT_VERSION, MAX_BYTES, PACKAGE_DIR

#: The synthetic preset whose test cohort the export measures (small: seconds to make).
TINY_PRESET = "tiny"
#: The repository of this source tree (where `make pretrained` puts its runs, logs/).
REPO = PACKAGE_DIR.parent.parent


# ----------------------------------------------------------------------------- paths
def portable(value, repo: Path = REPO, run_dir: Path | None = None):
    """`value` (a provenance dict, list or string) with every absolute path made
    machine-independent: relative to `repo` when inside it (`logs/train/RUN`), else
    relative to the run folder's parent (`RUN/checkpoints`), else `~/...` under the home
    folder, else the file name alone. provenance.json holds no absolute path."""
    if isinstance(value, dict):
        return {k: portable(v, repo, run_dir) for k, v in value.items()}
    if isinstance(value, list):
        return [portable(v, repo, run_dir) for v in value]
    if not (isinstance(value, str) and value.startswith("/")):
        return value
    path = Path(value)
    bases = [(Path(repo), ""), *([(Path(run_dir).parent, "")] if run_dir else []),
             (Path.home(), "~/")]
    for base, prefix in bases:
        try:
            return prefix + path.relative_to(base).as_posix()
        except ValueError:
            continue
    return path.name



# ----------------------------------------------------------------------------- the run
def best_checkpoint(run_dir: Path) -> Path:
    """The run's best checkpoint (see the module docstring); SemkpError when none."""
    folder = run_dir / "checkpoints"
    found = sorted(p for p in folder.glob("epoch_*.ckpt") if not io.is_temp_or_hidden(p))
    if len(found) == 1:
        return found[0]
    if not found:
        raise SemkpError("no best checkpoint (checkpoints/epoch_*.ckpt) in this run; pass "
                         "ckpt=PATH", folder)
    last = folder / "last.ckpt"
    try:
        states = torch.load(last, map_location="cpu", weights_only=True).get("callbacks") or {}
    except Exception:
        states = {}
    for key, state in states.items():
        best = state.get("best_model_path") if isinstance(state, dict) else None
        if str(key).startswith("ModelCheckpoint") and state.get("monitor") and best:
            if (folder / Path(best).name).is_file():
                return folder / Path(best).name
    raise SemkpError(f"{len(found)} epoch_*.ckpt files and no best one named in last.ckpt; "
                     "pass ckpt=PATH", folder)


def read_status(run_dir: Path) -> dict:
    """status.json of a run that ended well, with test metrics (SemkpError otherwise)."""
    path = run_dir / "status.json"
    try:
        status = json.loads(path.read_text())
    except FileNotFoundError:
        raise SemkpError("no status.json: not a finished run of semkp.train", path) from None
    except (OSError, ValueError) as e:
        raise SemkpError(f"unreadable status.json ({type(e).__name__})", path) from None
    if status.get("status") not in ("ok", "success"):
        raise SemkpError(f"the run did not end well (status {status.get('status')!r}: "
                         f"{status.get('error')})", path)
    if not any(k.startswith("test/") for k in (status.get("metrics") or {})):
        raise SemkpError("the run has no test metrics (trained with test=false?); the bundled "
                         "model's provenance needs them", path)
    return status


def read_config(run_dir: Path) -> dict:
    """The run's config.yaml as plain values, resolved where it can be outside the run
    (paths.output_dir is the run directory; anything else unresolvable stays as text)."""
    from omegaconf import OmegaConf
    path = run_dir / "config.yaml"
    try:
        cfg = OmegaConf.load(path)
    except FileNotFoundError:
        raise SemkpError("no config.yaml: not a run directory of semkp.train", path) from None
    except Exception as e:
        raise SemkpError(f"unreadable config ({type(e).__name__})", path) from None
    if "paths" in cfg:
        cfg.paths.output_dir = str(run_dir)
    try:
        return OmegaConf.to_container(cfg, resolve=True)
    except Exception:
        return OmegaConf.to_container(cfg, resolve=False)


def data_provenance(config: dict, run_dir: Path) -> dict:
    """{kind, digest (the synthetic generator config's), preset, cohorts} of the run's data."""
    source = ((config.get("data") or {}).get("source") or {})
    kind = source.get("kind")
    out = {"kind": kind, "digest": None, "preset": None}
    if kind == "synthetic":
        from semkp.synthetic import parse_config
        try:
            g = parse_config(source.get("generator"))
        except SemkpError as e:
            raise SemkpError(f"the run's synthetic generator config: {e}", run_dir / "config.yaml") from None
        out.update(digest=g.digest(), cohorts=dict(g.cohorts), n_points=g.n_points)
        try:  # the preset's name, as Hydra recorded the run's choices
            import yaml
            hydra = yaml.safe_load((run_dir / ".hydra" / "hydra.yaml").read_text())
            out["preset"] = hydra["hydra"]["runtime"]["choices"].get("synthetic@data.source.generator")
        except Exception:
            pass
    elif kind == "folder":
        out["root"] = source.get("root")
    return out


# ----------------------------------------------------------------------------- the file
def bundle_bytes(ckpt_path: Path) -> tuple[bytes, dict]:
    """(the bundle file's bytes, its meta) from a checkpoint of semkp.train."""
    from semkp.inference import read_checkpoint
    ckpt = read_checkpoint(ckpt_path)
    meta = dict(ckpt["hyper_parameters"]["meta"])
    weights = {k[len("net."):]: v.detach().to("cpu") for k, v in ckpt["state_dict"].items()
               if k.startswith("net.")}
    if not weights:
        raise SemkpError("checkpoint state_dict has no 'net.' weights", ckpt_path)
    # float32 and own storage each: torch.save writes whole storages, so a view would
    # drag its base along; half precision would change the metrics recorded below
    weights = {k: (v.float() if v.is_floating_point() else v).contiguous().clone()
               for k, v in weights.items()}
    buf = _io.BytesIO()
    torch.save({"format": FORMAT, "format_version": FORMAT_VERSION, "state_dict": weights,
                "meta": meta}, buf)
    data = buf.getvalue()
    if len(data) > MAX_BYTES:
        raise SemkpError(f"the bundle would be {len(data) / 2**20:.1f} MiB, more than the "
                         f"{MAX_BYTES / 2**20:.0f} MiB that ship in the package (a smaller "
                         "backbone: preset=cpu)", ckpt_path)
    return data, meta


def tiny_metrics(weights: Path, cache_dir: str | Path | None = None, log=print) -> dict:
    """The model's metrics on the tiny synthetic preset's test cohort (semkp.inference.evaluate's
    numbers; the slow test reproduces them through `semkp.inference.evaluate ckpt=pretrained`)."""
    from semkp.inference.evaluate import _scans_from_folder, evaluate_dataset
    from semkp.inference import load_model
    from semkp.synthetic import ensure_synthetic, load_preset
    g = load_preset(TINY_PRESET)
    root = ensure_synthetic(g, cache_dir, progress=False, log=log)
    predictor = load_model(weights)
    with tempfile.TemporaryDirectory() as d:
        res = evaluate_dataset(predictor, _scans_from_folder(root / "test", predictor), Path(d),
                               n_render=0, progress=False, log=log)
    o, arg = res["overall"], res["extraction"]["argmax"]
    return {"preset": TINY_PRESET, "digest": g.digest(), "subset": "test",
            "n_scans": res["n_scans"], "method": res["method"], "rmse_cm": o["rmse_cm"],
            "pck2": o["pck2"], "pck5": o["pck5"], "pck10": o["pck10"], "heat_mse": o["heat_mse"],
            "argmax_rmse_cm": arg["rmse_cm"]}


def export(run_dir: str | Path, ckpt: str | Path | None = None, out_dir: str | Path | None = None,
           tiny: bool = True, cache_dir: str | Path | None = None, log=print) -> dict:
    """Write model.pt and provenance.json (module docstring) to `out_dir`; returns the
    provenance. SemkpError on bad input, and then nothing is written."""
    from semkp.inference import load_model
    from semkp.provenance import code_version
    run_dir = Path(run_dir).expanduser().resolve()
    if not run_dir.is_dir():
        raise SemkpError("run directory not found", run_dir)
    status, config = read_status(run_dir), read_config(run_dir)
    best = best_checkpoint(run_dir) if ckpt is None else None
    source = best if ckpt is None else Path(ckpt).expanduser().resolve()
    tested = ckpt is None or _same_file(source, _best_or_none(run_dir))
    data, meta = bundle_bytes(source)
    weights_out = Path(out_dir or PACKAGE_DIR) / "model.pt"
    with io.atomic_path(weights_out) as tmp_w, io.atomic_path(weights_out.with_name("provenance.json")) as tmp_p:
        tmp_w.write_bytes(data)
        predictor = load_model(tmp_w)  # the file loads as every command will load it
        step = _checkpoint_step(source)
        prov = {
            "format": FORMAT, "format_version": FORMAT_VERSION, "file": weights_out.name,
            "sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data),
            "exported": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "backbone": meta["backbone"].get("_target_"),
            "parameters": int(sum(p.numel() for p in predictor.net.parameters())),
            "keypoints": list(predictor.schema.names), "n_points": predictor.n_points,
            "run": str(run_dir), "checkpoint": source.name, **step,
            "code": status.get("code"), "export_code": code_version(),
            "data": data_provenance(config, run_dir),
            # semkp.train's test of the best checkpoint (argmax keypoints, cm; PCK shares)
            "test_metrics": {k: v for k, v in sorted((status.get("metrics") or {}).items())
                             if k.startswith("test/")} if tested else None,
            "test_metrics_note": None if tested else (
                "the run's test metrics are its best checkpoint's, not this one's"),
            "tiny_metrics": tiny_metrics(tmp_w, cache_dir, log) if tiny else None,
            "config": config,
        }
        if meta.get("shape_decoder_fit") is not None:
            # the decoder training fitted into the checkpoint: how its knobs were chosen,
            # as `python -m semkp.shape bundle=true` records a refit
            prov["shape_decoder"] = meta["shape_decoder_fit"]
        prov = portable(prov, REPO, run_dir)  # run, config paths: no machine's absolute path
        tmp_p.write_text(json.dumps(prov, indent=1, default=str) + "\n")
    log(f"export: {weights_out} ({len(data) / 2**20:.2f} MiB, {prov['parameters']} parameters) "
        f"and provenance.json from {source}")
    return prov


def _best_or_none(run_dir: Path) -> Path | None:
    try:
        return best_checkpoint(run_dir)
    except SemkpError:
        return None


def _same_file(a: Path, b: Path | None) -> bool:
    return b is not None and a.resolve() == b.resolve()


def _checkpoint_step(path: Path) -> dict:
    """{epoch, global_step} of a Lightning checkpoint (empty if it holds none)."""
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
        return {"epoch": int(ck["epoch"]), "global_step": int(ck["global_step"])}
    except Exception:
        return {}


# ----------------------------------------------------------------------------- CLI
USAGE = ("usage: python -m semkp.pretrained.export run=RUN_DIR [ckpt=PATH] [out=DIR] "
         "[tiny=true|false] [cache_dir=DIR]")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    opts = dict(a.split("=", 1) for a in argv if "=" in a)
    if (not opts.get("run") or set(opts) - {"run", "ckpt", "out", "tiny", "cache_dir"}
            or any("=" not in a for a in argv)):
        print(USAGE, file=sys.stderr)
        return 2
    tiny = opts.get("tiny", "true").lower()
    if tiny not in ("true", "false"):
        print(f"error: tiny={opts['tiny']}: expected true or false", file=sys.stderr)
        return 2
    try:
        export(opts["run"], opts.get("ckpt") or None, opts.get("out") or None, tiny == "true",
               opts.get("cache_dir") or None, log=lambda s: print(s, file=sys.stderr))
    except SemkpError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
