"""Exploration (validation scans only): the heat fit with the peak height free.

    python experiments/heat_fit/free_peak.py CKPT CACHE.pkl      # CACHE from cache_validation.py

The stored heat fit reads d = s sqrt(-log(h / h_peak)) with h_peak the hottest point
near the start: in a hole (the keypoint's cameras missing) that is a rim point, so the
rim reads as distance 0. The target is a Gaussian of the distance, log h = log h0 -
d^2 / s^2, so with the keypoint x = start + U a in the tangent plane and each point's
in-plane offset u and normal offset v from the start,

    log h_i = c + b . u_i - g (|u_i|^2 + v_i^2),     g = 1 / s^2, a = b / (2 g),

is linear in (c, b, g): a weighted least-squares fit (weights h^2, as the noise of log h
is that of h over h) with h0 free, which can put the peak inside the hole. Printed: the
validation RMSE (cm) per input kind of the searched keypoints, fitted (stored fit /
free peak) and jointly refined at tau, and the occluded keypoint's ratio to clean.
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


def free_peak_fit(heat, points, start, radius, min_relative=0.2, weight_power=2.0, iterations=0,
                  hole_ratio=None, fallback=None):
    """heat (n, m), points (n, 3), start (m, 3) -> (m, 3): the log-quadratic fit per
    keypoint (module docstring); keeps the start where it fails (fewer than 8 points,
    g <= 0, a move beyond the radius). hole_ratio: only where the fitted peak h0 is at
    least this many times the hottest point seen (a hole), else `fallback`'s keypoint."""
    h = heat.double().numpy()
    p = points.double().numpy()
    out = start.copy()
    for j in range(start.shape[0]):
        d = np.linalg.norm(p - start[j], axis=1)
        near = d <= radius
        if near.sum() < 8:
            continue
        peak = h[near, j].max()
        sel = near & (h[:, j] >= min_relative * peak) & (h[:, j] > 0)
        if sel.sum() < 8:
            continue
        q, hj = p[sel] - start[j], h[sel, j]
        w0 = hj / hj.sum()
        c = (w0[:, None] * q).sum(0)
        dq = (q - c) * np.sqrt(w0)[:, None]
        _, vec = np.linalg.eigh(dq.T @ dq)
        u, v = q @ vec[:, 1:], q @ vec[:, 0]
        y = np.log(hj)
        X = np.column_stack([np.ones(len(y)), u, -(u * u).sum(1) - v * v])
        wt = hj ** weight_power
        theta = np.linalg.lstsq(X * np.sqrt(wt)[:, None], y * np.sqrt(wt), rcond=None)[0]
        g = theta[3]
        if not g > 0:
            continue
        a = theta[1:3] / (2 * g)
        if np.linalg.norm(a) > radius:
            continue
        if hole_ratio is not None:
            log_h0 = theta[0] + theta[1:3] @ theta[1:3] / (4 * g)
            if log_h0 < np.log(hole_ratio * hj.max()):
                out[j] = fallback[j]
                continue
        out[j] = start[j] + vec[:, 1:] @ a
    return out


def main(ck, cache):
    pred = load_model(ck)
    dec = pred.decoder
    s0 = replace(dec.settings, shape_refine=0.0, heat_fit=0.0)
    R = dec.settings.heat_fit or 0.2
    rows = pickle.load(open(cache, "rb"))
    rows = [r for r in rows if r[0] in ("clean", "drop_keypoint 2 cameras", "row right_lower", "row left_lower")]
    data = []
    for key, scored, truth, heat, pts in rows:
        h = heat.float()
        d = search(find_candidates(h, pts, s0), dec.model, s0)
        data.append((key, scored, truth, h, pts, d.keypoints))
    fits = {
        "searched": lambda h, p, O: O,
        f"stored fit r={R:g}": lambda h, p, O: fit_keypoints(h[None], p[None], torch.from_numpy(O)[None], R)[0].numpy(),
    }
    for radius in (R, 0.25, 0.3):
        for wp in (1.0, 2.0):
            fits[f"free peak r={radius:g} w=h^{wp:g}"] = (lambda rr, ww: lambda h, p, O: free_peak_fit(h, p, O, rr, weight_power=ww))(radius, wp)
    if len(sys.argv) > 3 and sys.argv[3] == "hybrid":
        stored = fits[f"stored fit r={R:g}"]
        fits = {k: v for k, v in fits.items() if k in ("searched", f"stored fit r={R:g}")}
        for radius in (R, 0.25):
            for hr in (1.05, 1.1, 1.2, 1.4):
                fits[f"hybrid r={radius:g} h0>{hr:g}peak"] = (lambda rr, hh: lambda h, p, O: free_peak_fit(
                    h, p, O, rr, weight_power=2.0, hole_ratio=hh, fallback=stored(h, p, O)))(radius, hr)
    for name, f in fits.items():
        X = [f(h, p, O) for key, scored, truth, h, p, O in data]
        for tau in (0.0, 1e-3):
            res = {}
            for (key, scored, truth, h, p, O), x in zip(data, X):
                e = np.linalg.norm(dec.model.map_refine(x, tau) - truth, axis=1)[scored] * 100
                res.setdefault(key, []).extend(list(e ** 2))
            r = {k: np.sqrt(np.mean(v)) for k, v in res.items()}
            print(f"{name:28s} tau={tau:g}  " + "  ".join(f"{k[:14]}={v:.3f}" for k, v in r.items())
                  + f"  ratio={r['drop_keypoint 2 cameras'] / r['clean']:.3f}", flush=True)


if __name__ == "__main__":
    main(*sys.argv[1:3])  # a third argument `hybrid`: the free peak only in holes
