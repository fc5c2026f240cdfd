"""The shape decoder against `refined` under the rig's faults (issue 27, item 5).

One checkpoint, its scans clean and under drop_keypoint, row, strays and cut (conf/fault/),
scored twice from the same heat: with the checkpoint's shape decoder (method shape) and
without it (refined). The network runs once per input (a one-entry cache), so the two
differ only in the decoding. Writes OUT/faults_LABEL.json: semkp.robustness's per
(fault, severity) rows for each method (since 2026-12-22's fourth session with the occlusion
ratio's bootstrap interval and the plausibility per fault), and under "input_flags" the
plausibility and the peak heat as flags of inputs with RMSE > 10 cm, per method.

    python experiments/shape_decoder/measure_faults.py CKPT LABEL [LIMIT]
"""
import copy
import hashlib
import json
import sys
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

from semkp.cli import CONF_DIR
from semkp.data import datamodule_for_checkpoint
from semkp.inference import load_model
from semkp.robustness.metrics import input_flags, summarize
from semkp.robustness.run import Options, run_faults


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


def main(ckpt, label, limit=40):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("robustness", overrides=["faults='drop_keypoint,row,strays,cut'",
                                               f"limit={limit}", "progress=false"])
    shape = load_model(ckpt)
    assert shape.decoder is not None, "the checkpoint has no shape decoder"
    shape.net = OnceNet(shape.net)
    refined = copy.copy(shape)
    refined.decoder = None          # method auto -> refined, the same (cached) network
    opt = Options.from_config(cfg, shape.schema)
    dm = datamodule_for_checkpoint(cfg.data, shape.meta)
    records, _ = run_faults([shape, refined], dm.files["test"], opt, log=lambda s: None)
    out = {m: summarize(r, 0.6) for m, r in zip(("shape", "refined"), records)}
    # every input, clean and faulted: the plausibility as a flag of inputs > 10 cm off
    out["input_flags"] = {m: input_flags(r) for m, r in zip(("shape", "refined"), records)}
    path = Path(__file__).parent / f"faults_{label}.json"
    path.write_text(json.dumps(out, indent=1, default=float) + "\n")
    for m in ("shape", "refined"):
        for r in out[m]:
            ratio = r["rmse_affected_cm"] / r["rmse_affected_clean_cm"] if r["affected"] else float("nan")
            print(f"{m:8s} {r['fault']:14s} {str(r['severity']):10s} all {r['rmse_all_cm']:.2f} "
                  f"affected {r['rmse_affected_cm']:.2f} (clean {r['rmse_affected_clean_cm']:.2f}, x{ratio:.2f})")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else 40)
