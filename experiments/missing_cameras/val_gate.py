"""Exploration (validation scans only): a different heat fit only on scans that miss a camera.

    python experiments/missing_cameras/val_gate.py CKPT CACHE.pkl   # CACHE: experiments/heat_fit/cache_validation.py

The clean validation scans keep the checkpoint's decoder; on every faulted input of the
cache (a keypoint's two main cameras dropped, a lower row lost: each misses cameras) the
searched keypoints are fitted by a policy (the free peak for all keypoints, the free peak
where the support is low, the blend at another share; radius; tau). Printed per policy:
RMSE (cm) of the occluded keypoint, of the other keypoints of the same inputs (controls),
of the lost rows' leg tops, and the occluded keypoint over its clean error.
"""
import pickle
import sys
from dataclasses import replace

import numpy as np
import torch

from semkp.inference import load_model
from semkp.shape.decode import find_candidates, search
from semkp.shape.heat_fit import fit_keypoints

torch.set_num_threads(1)
OCC = "drop_keypoint 2 cameras"


def fits(dec, rows):
    s = dec.settings
    s0 = replace(s, shape_refine=0.0)
    out = []
    for key, scored, truth, heat, pts in rows:
        h = heat.float()
        d = search(find_candidates(h, pts, s0), dec.model, s0)
        start = torch.from_numpy(np.asarray(d.keypoints, np.float64))[None]
        f = {}
        for r in sorted({s.heat_fit, 0.25, 0.3}):
            for peak in ("local", "free"):
                f[peak, r] = fit_keypoints(h[None], pts[None], start, r, peak=peak)[0].numpy()
        f["adopted"] = fit_keypoints(h[None], pts[None], start, s.heat_fit, peak=s.heat_fit_peak,
                                     support_ref=s.support_ref, hole_support=s.hole_support,
                                     share=s.heat_fit_share)[0].numpy()
        cnt = (np.linalg.norm(pts.double().numpy()[None] - f["local", s.heat_fit][:, None], axis=-1) <= 0.08).sum(1)
        out.append(dict(key=key, scored=np.asarray(scored, bool), truth=truth, O=d.keypoints,
                        placed=np.asarray(d.placed, bool), f=f, cnt=cnt))
    return out


def expected_losses(pred):
    """Per input of the cache, in its order: each keypoint's expected share of points
    from the cameras the input misses (the clean validation scans' mean share per camera
    within 10 cm), (m,)."""
    sys.path.insert(0, "/work/main/experiments/shape_decoder")
    from semkp import io
    from semkp.robustness.camera_faults import neighbourhood_counts
    from semkp.robustness.faults import apply_fault, fault_rng
    from validation_occlusions import setup
    opt, faults, files, _ = setup(pred)
    scans = [io.read_npz(f) for f in files]
    shares = []
    for scan in scans:
        ids, counts = neighbourhood_counts(scan, 0.10)
        full = np.zeros((scan.m, 17))
        full[:, ids] = counts
        shares.append(full / np.maximum(full.sum(1, keepdims=True), 1))
    E = np.mean(shares, 0)
    out = []
    for scan in scans:
        out.append(E[:, np.setdiff1d(np.arange(17), np.unique(scan.camera))].sum(1))
        for f in faults:
            for x in apply_fault(scan, f, fault_rng(opt.seed, f, scan.name), opt.fault_settings):
                if x.affected.any():
                    out.append(E[:, np.setdiff1d(np.arange(17), np.unique(x.scan.camera))].sum(1))
    return out


def main(ck, cache):
    pred = load_model(ck)
    dec = pred.decoder
    s = dec.settings
    print(ck, "radius", s.heat_fit, "peak", s.heat_fit_peak, "share", s.heat_fit_share, "tau", s.shape_refine)
    data = fits(dec, pickle.load(open(cache, "rb")))
    losses = expected_losses(pred)
    assert len(losses) == len(data), (len(losses), len(data))
    for d, l in zip(data, losses):
        d["loss"] = l
    ref = np.median(np.stack([d["cnt"] for d in data if d["key"] == "clean"]), 0).astype(float)
    M = dec.model
    clean_err = {}
    for d in data:
        if d["key"] == "clean":
            X = M.map_refine(np.where(d["placed"][:, None], d["O"], d["f"]["adopted"]), s.shape_refine)
            clean_err[tuple(d["truth"].ravel().round(6))] = np.linalg.norm(X - d["truth"], axis=1) * 100

    def run(name, pick, tau=s.shape_refine, weights=None):
        acc = {"occ": [], "ctl": [], "row": [], "clean_of_occ": []}
        for d in data:
            if d["key"] == "clean":
                continue
            X = np.where(d["placed"][:, None], d["O"], pick(d))
            w = None if weights is None else weights(d)
            e = np.linalg.norm(M.map_refine(X, tau, weights=w) - d["truth"], axis=1) * 100
            if d["key"] == OCC:
                acc["occ"] += list(e[d["scored"]] ** 2)
                acc["ctl"] += list(e[~d["scored"]] ** 2)
                acc["clean_of_occ"] += list(clean_err[tuple(d["truth"].ravel().round(6))][d["scored"]] ** 2)
            else:
                acc["row"] += list(e[d["scored"]] ** 2)
        r = {k: np.sqrt(np.mean(v)) for k, v in acc.items()}
        print(f"{name:30s} occluded {r['occ']:.3f} (x{r['occ'] / r['clean_of_occ']:.3f})  controls {r['ctl']:.3f}"
              f"  rows {r['row']:.3f}", flush=True)

    run("adopted", lambda d: d["f"]["adopted"])
    for R in sorted({s.heat_fit, 0.25, 0.3}):
        run(f"local {R}", lambda d, R=R: d["f"]["local", R])
        run(f"free {R}", lambda d, R=R: d["f"]["free", R])
        for a in (0.5, 0.75):
            run(f"blend {a} {R}", lambda d, R=R, a=a: (1 - a) * d["f"]["local", R] + a * d["f"]["free", R])
        for t in (0.5, 0.7):
            def hole(d, R=R, t=t):
                q = d["cnt"] / ref
                sw = q / np.median(q) < t
                return np.where(sw[:, None], d["f"]["free", R], d["f"]["adopted"])
            run(f"hole<{t} {R}", hole)
        for t in (0.15, 0.25, 0.4):
            run(f"camera-gated free {R} loss>={t}", lambda d, R=R, t=t: np.where(
                (d["loss"] >= t)[:, None], d["f"]["free", R], d["f"]["adopted"]))
            gated = lambda d, R=R: np.where((d["loss"] >= 0.25)[:, None], d["f"]["free", R], d["f"]["adopted"])
            for hi in (0.7, 0.8, 0.9):
                for w in (0.02, 0.1, 0.3):
                    run(f"  + weight {w} where loss>={hi}", gated,
                        weights=lambda d, hi=hi, w=w: np.where(d["loss"] >= hi, w, 1.0))
        for tau in (2e-3,):
            run(f"free {R} tau {tau}", lambda d, R=R: d["f"]["free", R], tau)
    print(f"clean (adopted): {np.sqrt(np.mean(np.concatenate(list(clean_err.values())) ** 2)):.3f}")


if __name__ == "__main__":
    main(*sys.argv[1:3])
