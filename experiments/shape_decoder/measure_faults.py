"""The shape decoder against `refined` under the rig's faults (issue 27, item 5).

One checkpoint, its scans clean and under drop_keypoint, row, strays and cut (conf/fault/),
scored twice from the same heat: with the checkpoint's shape decoder (method shape) and
without it (refined). The network runs once per input (a one-entry cache), so the two
differ only in the decoding. Writes OUT/faults_LABEL.json: semkp.robustness's per
(fault, severity) rows for each method (since 2026-12-22's fourth session with the occlusion
ratio's bootstrap interval and the plausibility per fault), and under "input_flags" the
plausibility and the peak heat as flags of inputs with RMSE > 10 cm, per method.

    python experiments/shape_decoder/measure_faults.py CKPT LABEL [LIMIT] [missing=H1,H2]
        [refine=T1,T2]

`missing=` adds the checkpoint's decoder at other placement heats (methods
"shape_missing_H", decoded from the same heats), `refine=` at other joint-refinement
variances (DecoderSettings.shape_refine, m^2; methods "shape_refine_T"), and under
"vs_shape" per (fault,
severity) the affected keypoints' RMSE difference to the stored decoder with a 95 %
bootstrap interval over scans (paired: the same inputs).
"""
import copy
import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir

from semkp.cli import CONF_DIR
from semkp.data import datamodule_for_checkpoint
from semkp.inference import load_model
from semkp.inference.bootstrap import scan_interval
from semkp.robustness.metrics import affected_sums, input_flags, summarize
from semkp.robustness.run import Options, run_faults
from semkp.shape import ShapeDecoder


class OnceNet(torch.nn.Module):
    """The network with a two-entry cache keyed by its input's bytes (a scan and its
    mirror image: the predictors' heats are mirror-averaged, semkp.models.mirror)."""

    def __init__(self, net):
        super().__init__()
        self.net, self.cache = net, {}

    def forward(self, x, nbrs=None):
        key = hashlib.sha1(x.detach().cpu().numpy().tobytes()).hexdigest()
        if key not in self.cache:
            if len(self.cache) >= 2:
                self.cache.pop(next(iter(self.cache)))
            self.cache[key] = self.net(x, nbrs)
        return self.cache[key]


def affected_difference(a, b, n_boot=2000, seed=0):
    """Records a, b of one (fault, severity), the same inputs in the same order ->
    RMSE(b) - RMSE(a) over the affected keypoints, cm, with a 95 % bootstrap interval
    resampling scans (semkp.robustness.metrics.affected_sums: a scan's inputs together)."""
    assert [(r.scan, r.detail) for r in a] == [(r.scan, r.detail) for r in b]
    scans, sb, sa, n = affected_sums(b, a)
    if not n.sum():
        return None
    d = lambda idx: np.sqrt(sb[idx].sum(-1) / n[idx].sum(-1)) - np.sqrt(sa[idx].sum(-1) / n[idx].sum(-1))
    low, high = scan_interval(d, len(scans), n_boot, seed)
    return {"diff_cm": float(d(np.arange(len(scans)))), "low_cm": float(low), "high_cm": float(high)}


def by_fault(records) -> dict:
    """{(fault, severity): its records, in order}."""
    out = {}
    for r in records:
        out.setdefault((r.fault, r.severity), []).append(r)
    return out


def main(ckpt, label, limit=40, missing=(), refine=()):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("robustness", overrides=["faults='drop_keypoint,row,strays,cut'",
                                               f"limit={limit}", "progress=false"])
    shape = load_model(ckpt)
    assert shape.decoder is not None, "the checkpoint has no shape decoder"
    shape.net = OnceNet(shape.net)
    refined = copy.copy(shape)
    refined.decoder = None          # method auto -> refined, the same (cached) network
    methods, predictors = ["shape", "refined"], [shape, refined]
    variants = [(f"shape_missing_{h:g}", {"missing_heat": float(h)}) for h in missing]
    variants += [(f"shape_refine_{t:g}", {"shape_refine": float(t)}) for t in refine]
    for name, change in variants:   # the same decoder, another placement heat or refinement
        p = copy.copy(shape)
        p.decoder = ShapeDecoder(shape.decoder.model, dataclasses.replace(shape.decoder.settings, **change))
        methods.append(name)
        predictors.append(p)
    opt = Options.from_config(cfg, shape.schema)
    dm = datamodule_for_checkpoint(cfg.data, shape.meta)
    records, _ = run_faults(predictors, dm.files["test"], opt, log=lambda s: None)
    out = {m: summarize(r, 0.6) for m, r in zip(methods, records)}
    out["stored_missing_heat"] = shape.decoder.settings.missing_heat
    # every input, clean and faulted: the plausibility as a flag of inputs > 10 cm off
    out["input_flags"] = {m: input_flags(r) for m, r in zip(methods, records)}
    out["stored_shape_refine"] = shape.decoder.settings.shape_refine
    if variants:
        base = by_fault(records[0])
        out["vs_shape"] = {}
        for m, rs in zip(methods[2:], records[2:]):
            other = by_fault(rs)
            out["vs_shape"][m] = {f"{k[0]} {k[1]}": affected_difference(base[k], other[k]) for k in base}
    path = Path(__file__).parent / f"faults_{label}.json"
    path.write_text(json.dumps(out, indent=1, default=float) + "\n")
    for m in methods:
        for r in out[m]:
            ratio = r["rmse_affected_cm"] / r["rmse_affected_clean_cm"] if r["affected"] else float("nan")
            print(f"{m:8s} {r['fault']:14s} {str(r['severity']):10s} all {r['rmse_all_cm']:.2f} "
                  f"affected {r['rmse_affected_cm']:.2f} (clean {r['rmse_affected_clean_cm']:.2f}, x{ratio:.2f})")


    for m, rows in out.get("vs_shape", {}).items():
        for k, v in rows.items():
            if v is not None:
                print(f"{m} - shape, {k}: {v['diff_cm']:+.2f} cm [{v['low_cm']:+.2f}, {v['high_cm']:+.2f}]")


if __name__ == "__main__":
    pos = [a for a in sys.argv[1:] if "=" not in a]
    kw = dict(a.split("=", 1) for a in sys.argv[1:] if "=" in a)
    main(pos[0], pos[1], int(pos[2]) if len(pos) > 2 else 40,
         tuple(float(h) for h in kw.get("missing", "").split(",") if h),
         tuple(float(t) for t in kw.get("refine", "").split(",") if t))
