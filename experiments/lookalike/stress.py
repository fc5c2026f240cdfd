"""The thirty-sixth (preregistered_2026-12-24.md): the real scan's leg-top look-alikes put
into each scan's own heat, decoded by the checkpoint's decoder.

    python experiments/lookalike/stress.py CKPT CACHE.pkl [weights=0.3,1,3] [shift=0.12]
        [hotter=1.1] [neck=0] [snap=0] [label=NAME]

CACHE.pkl: heats.py's cache of the same checkpoint. Per collection it prints the RMSE (cm)
of refined and of the decoder (the stored weight, then each of `weights`) on the clean
and the stretched heats, and the share of scans whose four leg tops all came back to the
true side ("legs back"); then the pooled out-of-distribution rows and the scan flag's
AUROCs (energy and lowest peak heat, scans with decoder RMSE > 10 cm). `neck=D` (m): the
neck gets a look-alike too, D above its peak (the real scan's neck was 14 cm up on the
raised head); 0 (the pre-registered test): hip and neck untouched. `snap=1`: each decoy
centred on the cloud's surface (`stretched`), the amendment of the pre-registration.
"""
from __future__ import annotations

import pickle
import sys
from dataclasses import replace

import numpy as np
import torch
from scipy.spatial import cKDTree

from semkp.inference import load_model
from semkp.inference.keypoints import confidence, extract_keypoints
from semkp.inference.uncertainty import auroc
from semkp.shape.decode import ShapeDecoder
from semkp.shape.fit import rmse_cm as rmse
from semkp.transfer.collections import REFERENCE

FORE, REAR, NECK = (1, 4), (0, 5), 3
INNER, OUTER = 0.10, 0.20   # metres: the decoy's taper, full within INNER, 0 at OUTER
FAR_SCAN_CM = 10.0
SNAP_SHARE = 0.8   # snap: a decoy centre at least this share of the shift out
LIMITS_CM = (FAR_SCAN_CM, 8.0, 6.0)


def offsets(shift: float, neck: float = 0.0) -> dict:
    """{keypoint: its look-alike's offset (3,) m}: leg tops `shift` along the race outward
    (fore legs ahead, -y; rear legs behind, +y), the neck `neck` up when > 0."""
    out = {j: np.array([0.0, -shift if j in FORE else shift, 0.0]) for j in FORE + REAR}
    if neck > 0:
        out[NECK] = np.array([0.0, 0.0, neck])
    return out


def stretched(points: np.ndarray, heat: np.ndarray, shift: float, hotter: float, neck: float = 0.0,
              snap: bool = False):
    """points (n, 3), heat (n, m) -> (heat with the look-alikes of `offsets` (n, m), the
    true peaks p0 (m, 3), the decoys' centres (m, 3)); the other channels as they were.
    The decoy centre is p0 + s; with `snap`, the cloud point nearest p0 + s among those
    at least SNAP_SHARE of the way out along s (12 cm ahead of a fore leg top there is
    often no surface, and the moved profile then peaks next to the true one), and the
    profile moved by the offset to that point."""
    tree = cKDTree(points)
    p0 = points[heat.argmax(0)].astype(np.float64)
    out, c = heat.copy(), p0.copy()
    for j, s in offsets(shift, neck).items():
        if snap:
            unit = s / np.linalg.norm(s)
            far = np.flatnonzero((points - p0[j]) @ unit >= SNAP_SHARE * np.linalg.norm(s))
            if len(far):
                s = points[far[np.argmin(np.linalg.norm(points[far] - (p0[j] + s), axis=1))]] - p0[j]
        c[j] = p0[j] + s
        r = np.linalg.norm(points - c[j], axis=1)
        near = np.flatnonzero(r < OUTER)
        taper = np.clip((OUTER - r[near]) / (OUTER - INNER), 0.0, 1.0)
        _, src = tree.query(points[near] - s)
        out[near, j] = np.maximum(heat[near, j], hotter * heat[src, j] * taper)
    return out, p0, c


def main(argv) -> int:
    ckpt, cache_path = argv[0], argv[1]
    args = dict(a.split("=", 1) for a in argv[2:])
    shift, hotter = float(args.get("shift", 0.12)), float(args.get("hotter", 1.1))
    neck = float(args.get("neck", 0.0))
    snap = args.get("snap", "0") in ("1", "true")
    p = load_model(ckpt)
    dec0 = p.decoder
    weights = [dec0.settings.weight] + [float(w) for w in args.get("weights", "0.3,1,3").split(",") if w]
    decs = [ShapeDecoder(dec0.model, replace(dec0.settings, weight=w)) for w in weights]
    cache = pickle.loads(open(cache_path, "rb").read())
    print(f"{args.get('label', ckpt)}: look-alikes {shift * 100:g} cm along the race, {hotter:g} x the "
          f"heat{f', the neck {neck * 100:g} cm up' if neck > 0 else ''}{', snapped to the surface' if snap else ''}; stored weight {weights[0]:g}")
    arms = ["refined"] + [f"w={w:g}" for w in weights]
    print("| collection | " + " | ".join(f"clean {a}" for a in arms) + " | "
          + " | ".join(f"stretched {a} (legs back)" for a in arms) + " |")
    print("|---|" + "---|" * (2 * len(arms)))
    pooled = {k: [] for k in ("clean", "stretched")}
    for name, scans in cache["collections"].items():
        rows = {k: {a: [] for a in arms} for k in pooled}
        back = {k: {a: [] for a in arms} for k in pooled}
        flags = {k: [] for k in pooled}
        for _, pts, heat, cam, truth in scans:
            h_s, p0, c = stretched(pts, heat, shift, hotter, neck, snap)
            for kind, h in (("clean", heat), ("stretched", h_s)):
                H, P = torch.from_numpy(h)[None], torch.from_numpy(pts)[None]
                ref = extract_keypoints(H, P, "refined", 0.03)[0].double().numpy()
                outs = [("refined", ref, None)]
                for a, d in zip(arms[1:], decs):
                    r = d.decode(H, P, camera=None if cam is None else cam[None])[0]
                    outs.append((a, r.keypoints, r.energy))
                for a, X, e in outs:
                    rows[kind][a].append(X)
                    moved = list(offsets(shift, neck))
                    back[kind][a].append(np.all(np.linalg.norm(X[moved] - p0[moved], axis=1)
                                                < np.linalg.norm(X[moved] - c[moved], axis=1)))
                flags[kind].append((rmse(outs[1][1], truth), outs[1][2],
                                    1.0 - float(confidence(H)[0].min())))
        T = np.stack([s[4] for s in scans])
        cells = []
        for kind in pooled:
            for a in arms:
                X = np.stack(rows[kind][a])
                cells.append(f"{rmse(X, T):.2f}" + (f" ({100 * np.mean(back[kind][a]):.0f} %)"
                                                     if kind == "stretched" else ""))
            if name != REFERENCE:
                pooled[kind].append(({a: np.stack(rows[kind][a]) for a in arms}, T,
                                     {a: np.array(back[kind][a]) for a in arms}, flags[kind]))
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
    cells = []
    for kind in pooled:
        for a in arms:
            X = np.concatenate([r[0][a] for r in pooled[kind]])
            T = np.concatenate([r[1] for r in pooled[kind]])
            cells.append(f"{rmse(X, T):.2f}" + (f" ({100 * np.mean(np.concatenate([r[2][a] for r in pooled[kind]])):.0f} %)"
                                                 if kind == "stretched" else ""))
    print(f"| **{len(pooled['clean'])} OOD pooled** | " + " | ".join(cells) + " |")
    print()
    for limit in LIMITS_CM:
        print(f"Scan flag at the stored weight, scans with decoder RMSE > {limit:g} cm"
              + (" (the pre-registered limit):" if limit == FAR_SCAN_CM else " (exploration):"))
        for what, kinds in (("clean + stretched", ("clean", "stretched")), ("stretched alone", ("stretched",)),
                            ("clean alone", ("clean",))):
            f = np.array([x for k in kinds for r in pooled[k] for x in r[3]])
            bad = f[:, 0] > limit
            note = "" if bad.sum() >= 10 else " (under 10: not read)"
            print(f"- {what}: {int(bad.sum())} of {len(bad)}{note}; AUROC energy {auroc(f[:, 1], bad):.3f}, "
                  f"lowest peak heat {auroc(f[:, 2], bad):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
