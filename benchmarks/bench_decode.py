"""Speed of the shape decoder (semkp.shape, issue 27: <= 20 ms per 20000-point scan on one
core, vectorised).

The heat comes from a real model on real scans: the bundled model (or --ckpt) on the
default synthetic test collection's first --scans scans (generated on first use, as
`make train` does) and, to time the hard case, the same heat with every keypoint's
channel given a second, hotter mode 30 cm away (the search then has to look at many
configurations). The network's time is excluded: only `decode_scan` (candidates: top-k,
mode suppression, refinement; then the branch-and-bound search) is timed, on one thread.
Times: median and max over scans of the min wall time of --repeat runs, and the number
of configurations the search scored; the last column times the joint refinement
(ShapeModel.map_refine at tau 1e-3 m^2) on its own, which `decode_scan` adds when the
checkpoint's shape_refine is on, and the heat fit of the searched keypoints
(semkp.shape.heat_fit, at the checkpoint's heat_fit radius, 0.2 m where it is off),
which it adds when heat_fit is on; "decode" includes both as the checkpoint stores them.
A third case, where the checkpoint carries a camera table (semkp.shape.cameras), times the
missing-camera reading on: each scan without the right front leg top's two main cameras
(robustness's drop_keypoint), decoded with its camera ids, which adds a free-peak heat
fit and the weighted refinement.

    python benchmarks/bench_decode.py [--ckpt pretrained] [--scans 20] [--repeat 5]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from benchmarks.common import machine, table  # noqa: E402


def min_wall(fn, repeat: int) -> float:
    fn()
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", default="pretrained")
    ap.add_argument("--scans", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    torch.set_num_threads(1)
    from semkp import io
    from semkp.data import find_scans
    from semkp.inference import load_model
    from semkp.shape import decode_scan
    from dataclasses import replace
    from semkp.robustness.camera_faults import drop_cameras, keypoint_cameras
    from semkp.shape.decode import find_candidates, fit_searched, search
    from semkp.synthetic import ensure_synthetic
    from semkp.synthetic.config import load_preset

    p = load_model(a.ckpt)
    if p.decoder is None:
        print(f"{a.ckpt}: no shape decoder in this checkpoint (python -m semkp.shape ckpt=...)")
        return 1
    root = ensure_synthetic(load_preset("default"), n_jobs=2)
    files = find_scans(root / "test" / io.PREPROCESSED)[: a.scans]
    rows = []
    cases = ["model heat", "every keypoint with a hotter look-alike 30 cm away"]
    missing = "two cameras missing, the reading on"
    if p.decoder.settings.camera_ids is not None:
        cases.append(missing)
    for case in cases:
        t_all, t_cand, t_search, t_refine, t_fit, n_eval, n_pts = [], [], [], [], [], [], []
        for f in files:
            scan = io.read_npz(f)
            cam = None
            if case == missing:
                scan = drop_cameras(scan, keypoint_cameras(scan, 1, 2))
                cam = scan.camera
            pts = torch.from_numpy(scan.points.astype(np.float32))
            with torch.inference_mode():
                h = p.net(pts[None], None)[0].float()
            if case == cases[1]:
                # a second mode per channel: the heat shifted 30 cm along y, 10 % hotter
                shift = pts + torch.tensor([0.0, 0.3, 0.0])
                nearest = torch.cdist(pts, shift).argmin(1)
                h = torch.maximum(h, (h[nearest] * 1.1).clamp(max=1.0))
            s = replace(p.decoder.settings, missing_cameras=case == missing)
            t_all.append(min_wall(lambda: decode_scan(h, pts, p.decoder.model, s, cam), a.repeat))
            c = find_candidates(h, pts, s)
            t_cand.append(min_wall(lambda: find_candidates(h, pts, s), a.repeat))
            t_search.append(min_wall(lambda: search(c, p.decoder.model, s), a.repeat))
            found = search(c, p.decoder.model, s)
            t_refine.append(min_wall(lambda: p.decoder.model.map_refine(found.keypoints, 1e-3), a.repeat))
            radius = s.heat_fit or 0.2
            t_fit.append(min_wall(lambda: fit_searched(h, pts, found.keypoints, found.placed, radius), a.repeat))
            n_eval.append(found.evaluated)
            n_pts.append(len(pts))
        ms = lambda v: 1e3 * float(v)
        rows.append([case, f"{int(np.median(n_pts))}", ms(np.median(t_all)), ms(np.max(t_all)),
                     ms(np.median(t_cand)), ms(np.median(t_search)), int(np.median(n_eval)),
                     int(np.max(n_eval)), ms(np.median(t_refine)), ms(np.median(t_fit))])
    print(f"{machine()}; torch threads 1; {len(files)} scans of {root.name}/test; ckpt {a.ckpt}\n")
    print(table(["case", "points", "decode median ms", "decode max ms", "candidates ms",
                 "search ms", "configurations median", "max", "joint refinement ms",
                 "heat fit ms"], rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
