"""The network's heats on the transfer collections (or a split of a data root), cached for
the look-alike test (experiments/lookalike/).

    python experiments/lookalike/heats.py CKPT OUT.pkl [scans=24] [collections=all]
        [preset=default] [n_jobs=1] [root=DATA_ROOT split=val]

Each scan runs through the checkpoint as semkp.transfer scores it (semkp.inference's
input rows, seed 0; the mirror-averaged heat) and is kept as (name, points (n, 3) float32
m, heat (n, m) float32, camera ids (n,) or None, truth (m, 3) float64 m), so that the
decoder can be run on edited heats without the network. With `root=` the scans are that
data root's `split` (e.g. the validation scans the decoder's knobs are chosen on) instead
of the transfer collections; `split=val` is the validation part of ROOT's train cohort, as
training holds it out (semkp.data.split_cohort, conf/split/full.yaml: 10 %, seed 0).
"""
from __future__ import annotations

import pickle
import sys
from pathlib import Path

import numpy as np
import torch


def scans_of(predictor, files: list[Path]) -> list[tuple]:
    from semkp.data import ScanDataset
    from semkp.inference import input_rows
    ds = ScanDataset(files, target=predictor.meta.get("target") or {}, schema=predictor.schema)
    out = []
    for i in range(len(ds)):
        item = ds[i]
        sel = input_rows(item["points"].shape[0], item["name"], predictor.n_points,
                         predictor.min_points, 0, files[i])
        pts = torch.from_numpy(item["points"][sel]).to(predictor.device)
        with torch.inference_mode():
            heat = predictor.heat(pts[None])[0].float().cpu().numpy()
        cam = item.get("camera")
        out.append((item["name"], pts.float().cpu().numpy(), heat,
                    None if cam is None else np.asarray(cam)[sel],
                    np.asarray(item["keypoints"], np.float64)))
    return out


def main(argv) -> int:
    from semkp import io
    from semkp.data import find_scans, split_cohort
    from semkp.inference import load_model
    from semkp.transfer.collections import pick
    from semkp.transfer.run import ensure_collections
    ckpt, out_path = argv[0], Path(argv[1])
    args = dict(a.split("=", 1) for a in argv[2:])
    p = load_model(ckpt)
    if "root" in args:
        split = args.get("split", "val")
        if split == "val":
            files = {split: split_cohort(find_scans(Path(args["root"]) / "train" / io.PREPROCESSED), None, 0.1, 0)[1]}
        else:
            files = {split: find_scans(Path(args["root"]) / split / io.PREPROCESSED)}
    else:
        folders = ensure_collections(pick(args.get("collections", "all")), args.get("preset", "default"),
                                     int(args.get("scans", 24)), None, int(args.get("n_jobs", 1)))
        files = {name: find_scans(folder) for name, folder in folders.items()}
    cache = {"ckpt": ckpt, "collections": {}}
    for name, fs in files.items():
        cache["collections"][name] = scans_of(p, fs)
        print(f"{name}: {len(cache['collections'][name])} scans", flush=True)
    tmp = out_path.with_suffix(".tmp")
    tmp.write_bytes(pickle.dumps(cache, protocol=4))
    tmp.replace(out_path)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
