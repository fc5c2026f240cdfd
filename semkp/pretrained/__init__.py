"""The model bundled with semkp: keypoints on scans without training.

A PointNet++ trained on the default synthetic data set (`make pretrained`), shipped in
this folder so that `python -m semkp.inference.predict input=SCAN.ply` works on a fresh install:

    model.pt          the network weights and what inference needs (the "bundle" format)
    provenance.json   where they came from: the run's config, code commit, data-set
                      digest, its metrics on the synthetic test collection, and metrics on
                      the tiny preset (for the test that reproduces them)

The bundle format (`torch.load(path, weights_only=True)` reads it, nothing in it runs):

    {"format": "semkp-weights", "format_version": 1,
     "state_dict": {name: tensor},   # the backbone's own state_dict (no "net." prefix), float32
     "meta": {...}}                  # semkp.train.checkpoint_meta: backbone config, keypoint
                                     # schema, target form, n_points (plain values)

`semkp.inference.read_checkpoint` reads it as well as a Lightning checkpoint of
semkp.train, so every command that takes `ckpt=` (and `init_from=`) takes this file,
or its name `pretrained` (`resolve`). `python -m semkp.pretrained.export run=RUN_DIR`
writes both files from a finished training run.
"""
from __future__ import annotations

import json
from pathlib import Path

from semkp.errors import SemkpError

#: The name that stands for the bundled model wherever a checkpoint is asked for.
NAME = "pretrained"
FORMAT = "semkp-weights"
FORMAT_VERSION = 1
PACKAGE_DIR = Path(__file__).resolve().parent
#: Module attributes (not constants inlined in the functions) so tests can point them
#: at a bundle they made in a temporary folder.
WEIGHTS = PACKAGE_DIR / "model.pt"
PROVENANCE = PACKAGE_DIR / "provenance.json"
#: The bundled file must stay small enough to ship inside the package.
MAX_BYTES = 10 * 1024 * 1024


def path() -> Path:
    """The bundled weights file; SemkpError (naming it) when this installation has none."""
    if not Path(WEIGHTS).is_file():
        raise SemkpError("no bundled pretrained model in this installation (build it with "
                         "`make pretrained`, or export a run with `python -m "
                         "semkp.pretrained.export run=RUN_DIR`); or pass ckpt=PATH", WEIGHTS)
    return Path(WEIGHTS)


def provenance() -> dict:
    """provenance.json beside the weights ({} when it is missing or unreadable)."""
    try:
        data = json.loads(Path(PROVENANCE).read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def is_bundled(p: str | Path | None) -> bool:
    """Whether `p` is the bundled weights file."""
    if p is None:
        return False
    try:
        return Path(p).expanduser().resolve() == Path(WEIGHTS).resolve()
    except OSError:
        return False


def describe() -> str:
    """One line on the bundled model, for the commands that use it (no file: SemkpError)."""
    p = path()
    prov = provenance()
    bits = []
    if prov.get("backbone"):
        bits.append(str(prov["backbone"]).rsplit(".", 1)[-1])
    data = prov.get("data") or {}
    if data.get("digest"):
        bits.append(f"trained on {data.get('kind', 'synthetic')} data {data['digest']}")
    rmse = (prov.get("test_metrics") or {}).get("test/kp_rmse")
    if isinstance(rmse, (int, float)):
        bits.append(f"test RMSE {rmse:.2f} cm on its synthetic test collection")
    commit = (prov.get("code") or {}).get("git_commit")
    if commit:
        bits.append(f"code {str(commit)[:10]}")
    return f"the bundled pretrained model ({', '.join(bits) or 'no provenance.json'}): {p}"
