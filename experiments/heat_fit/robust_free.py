"""Exploration (validation scans only): the free peak read by the adopted fit's own robust
multilateration, with the peak's height as a fourth unknown.

    python experiments/heat_fit/robust_free.py CKPT CACHE.pkl FEATURES.pkl
    # CACHE from cache_validation.py, FEATURES from support_hybrid.py (its searched keypoints)

The adopted fit reads each point's distance as d_i = s sqrt(rho_i), rho_i = -log(h_i / h_peak),
h_peak the hottest point near the start: in a hole that is a rim point, read as distance 0.
The free peak of the package (`_free_peak`) is a log-quadratic least-squares fit (weights
h^2), looser than the local one on a complete heat. Here instead

    d_i = s sqrt(rho_i + t),   t = log(h0 / h_peak) >= 0,

with (x in the tangent plane, s, t) found by the same soft-L1 Levenberg-Marquardt, from
the local fit's solution and t = T0. t = 0 is the adopted fit; in a hole t > 0 lets the
rim be at a distance. Printed: the validation RMSE (cm) of the clean scans, the occluded
keypoint (its two main cameras dropped) and the lost lower rows, after the joint
refinement at the checkpoint's tau, for the adopted fit, the package's free and blend,
and this fit alone and blended with the adopted one.
"""
import pickle
import sys

import numpy as np
import torch

import semkp.shape.heat_fit as hf
from semkp.inference import load_model
from semkp.shape.decode import fit_searched

torch.set_num_threads(1)
OCC = "drop_keypoint 2 cameras"
T0 = 0.05
T_MAX = 4.0


def robust_free(qu0, qu1, qn2, ratio, vf, c2=hf.ROBUST_SCALE ** 2, iterations=30):
    """(B, m, K) numpy arrays -> a0, a1, s (B, m): the fit of the module docstring."""
    rho = -np.log(np.clip(ratio, hf.RATIO_EPS, 1.0))
    r = np.sqrt(rho)
    a = hf._levenberg_marquardt(qu0, qu1, qn2, r, vf, c2)               # the local fit: a0, a1, s
    p = np.concatenate([a, np.full((1,) + a.shape[1:], T0)])            # a0, a1, s, t
    eye = np.eye(4)

    def residual(p):
        a0, a1, s, t = p
        du0, du1 = a0[..., None] - qu0, a1[..., None] - qu1
        dist = np.maximum(np.sqrt(du0 * du0 + du1 * du1 + qn2), 1e-9)
        rt = np.sqrt(rho + t[..., None] + 1e-9)
        e = dist - s[..., None] * rt
        root = np.sqrt(1.0 + e * e / c2)
        return (du0, du1, dist, rt, e, root), (vf * (root - 1.0)).sum(-1) * (2.0 * c2)

    state, cost = residual(p)
    lam = np.full_like(cost, hf.DAMPING)
    for _ in range(iterations):
        du0, du1, dist, rt, e, root = state
        s = p[2][..., None]
        J = np.stack([du0 / dist, du1 / dist, -rt, -s / (2 * rt)], -2)  # (B, m, 4, K)
        Jw = J * (vf / root)[..., None, :]
        A = Jw @ J.swapaxes(-1, -2)
        g = (Jw @ e[..., None])[..., 0]
        A = A + lam[..., None, None] * (A * eye) + 1e-12 * eye
        step = np.linalg.solve(A, -g[..., None])[..., 0]
        p_new = p + np.moveaxis(step, -1, 0)
        p_new[3] = np.clip(p_new[3], 0.0, T_MAX)
        state_new, cost_new = residual(p_new)
        better = cost_new < cost
        p = np.where(better, p_new, p)
        state = tuple(np.where(better[..., None], sn, so) for sn, so in zip(state_new, state))
        cost = np.where(better, cost_new, cost)
        lam = np.clip(np.where(better, lam * 0.5, lam * 10.0), 1e-9, 1e9)
    robust_free.t.append(p[3].ravel())
    return p[:3]


robust_free.t = []


def main(ck, cache, feats):
    dec = load_model(ck).decoder
    M, tau, R = dec.model, dec.settings.shape_refine, dec.settings.heat_fit
    rows = pickle.load(open(cache, "rb"))
    data = pickle.load(open(feats, "rb"))
    assert len(rows) == len(data) and all(r[0] == d["key"] for r, d in zip(rows, data))
    print(ck, "radius", R, "tau", tau, flush=True)
    package_free = hf._free_peak

    def fits(peak, share=0.0, radius=R, free=package_free):
        hf._free_peak = free
        try:
            return [fit_searched(r[3].float(), r[4], d["O"], d["placed"], radius, peak, share=share)
                    for r, d in zip(rows, data)]
        finally:
            hf._free_peak = package_free

    def line(name, X):
        res = {}
        for d, x in zip(data, X):
            e = np.linalg.norm(M.map_refine(x, tau) - d["truth"], axis=1)[d["scored"]] * 100
            res.setdefault(d["key"], []).extend(list(e ** 2))
        r = {k: np.sqrt(np.mean(v)) for k, v in res.items()}
        print(f"{name:34s} clean {r['clean']:.3f}  occluded {r[OCC]:.3f}  x{r[OCC] / r['clean']:.3f}  "
              f"rows {r['row right_lower']:.2f} / {r['row left_lower']:.2f}", flush=True)

    local = [d["X"] for d in data]
    line("adopted (local)", local)
    pf = fits("free")
    line("package free", pf)
    for a in (0.25, 0.5):
        line(f"package blend {a}", [(1 - a) * l + a * f for l, f in zip(local, pf)])
    robust_free.t.clear()
    rf = fits("free", free=robust_free)
    t = np.concatenate(robust_free.t)
    print(f"  t: median {np.median(t):.3f}, share at 0 {np.mean(t == 0):.2f}, at T_MAX {np.mean(t == T_MAX):.2f}")
    line("robust free", rf)
    for a in (0.25, 0.5, 0.75):
        line(f"robust free blend {a}", [(1 - a) * l + a * f for l, f in zip(local, rf)])


if __name__ == "__main__":
    main(*sys.argv[1:4])
