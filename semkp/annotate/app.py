"""`python -m semkp.annotate root=ROOT [ckpt=PATH|pretrained] [port=8765]`: the command.

Builds the ScanFolder (folder.py) from conf/annotate.yaml, with a model's predictions
(ckpt=) or semkp.inference.predict's files (ROOT/predictions/ when it exists) and, with
preprocess=true, background preprocessing of saved scans (jobs.py); then serves the
page (server.py) on host:port until Ctrl-C. Bad input is one line "error: ..." and
exit status 1.
"""
from __future__ import annotations

import sys
from pathlib import Path

from semkp.errors import SemkpError


def build_folder(cfg):
    """A ScanFolder from the annotate config (see conf/annotate.yaml)."""
    from semkp import io
    from semkp.annotate.folder import ScanFolder
    from semkp.annotate.jobs import PreprocessJobs, PreprocessSettings
    from semkp.annotate.predictions import FilePredictions, ModelPredictions, resolve_checkpoint
    from semkp.scan import KeypointSchema

    if cfg.get("root") in (None, "", "???"):
        raise SemkpError("annotate needs root=DIR (a folder with clouds/*.ply, in the "
                         "original layout)")
    root = Path(str(cfg.root)).expanduser()
    if not root.is_dir():
        raise SemkpError("root folder not found", root)
    schema = KeypointSchema.from_config(cfg.keypoints)
    predictions, meta = None, None
    if cfg.get("ckpt") not in (None, ""):
        from semkp.inference import load_model
        predictor = load_model(resolve_checkpoint(cfg.ckpt), cfg.device, mirror=bool(cfg.get("mirror", True)))
        if predictor.schema.names != schema.names:
            raise SemkpError(f"the checkpoint's keypoints {list(predictor.schema.names)} are "
                             f"not those of keypoints= {list(schema.names)}; pass the "
                             "matching keypoints=NAME", predictor.path)
        try:  # method=shape on a checkpoint without a shape model: one line, now
            predictions = ModelPredictions(predictor, root / io.CLOUDS, method=cfg.method,
                                           radius=float(cfg.radius), seed=int(cfg.seed))
        except SemkpError as e:
            raise SemkpError(str(e), predictor.path) from None
        meta = predictor.meta
    else:
        folder = cfg.get("predictions") or root / "predictions"
        if Path(str(folder)).expanduser().is_dir():
            predictions = FilePredictions(str(folder), schema)
        elif cfg.get("predictions"):
            raise SemkpError("predictions folder not found", folder)
    jobs = None
    if cfg.preprocess:
        jobs = PreprocessJobs(root, PreprocessSettings(
            m=schema.m, n_points=int(cfg.n_points), seed=int(cfg.seed),
            max_snap_distance=float(cfg.max_snap_distance), target_form=cfg.target.form,
            eps=float(cfg.target.eps), t_coef=float(cfg.t_coef)))
    from semkp.inference import low_confidence_of, parse_low_confidence
    threshold, _ = low_confidence_of(meta, parse_low_confidence(cfg.get("low_confidence")))
    return ScanFolder(root, schema, predictions, jobs, threshold)


def main(cfg) -> int:
    """Hydra entry point body; serves until interrupted, returns the exit status."""
    from semkp.annotate.server import AnnotateServer
    try:
        folder = build_folder(cfg)
        try:
            server = AnnotateServer(folder, str(cfg.host), int(cfg.port), quiet=not cfg.verbose)
        except OSError as e:
            raise SemkpError(f"cannot listen on {cfg.host}:{cfg.port} ({e.strerror or e}); "
                             "pass another port=") from None
    except SemkpError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    n = len(folder.names())
    print(f"annotate: {n} scan(s) in {folder.root}; open {server.url}  (Ctrl-C stops)",
          flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
        if folder.jobs is not None:
            folder.jobs.close()  # a queued preprocessing still finishes
    return 0
