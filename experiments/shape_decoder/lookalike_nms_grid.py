"""Exploration (validation scans only): the real scan's look-alikes, simulated on heats.

    python experiments/shape_decoder/lookalike_nms_grid.py CKPT CACHE.pkl   # CACHE: experiments/heat_fit/cache_validation.py

Issue 27's real scan put the front legs 10-13 cm ahead, the rear legs 7-15 cm behind and
the neck 14 cm up, while the true points were hot. Simulated here on the 27 clean
validation scans' heats: each leg top's heat gets a copy 12 cm away (front legs ahead,
-y; rear legs behind, +y; the neck up, +z), 10 % hotter (h' = max(h, 1.1 h(p - delta))).
Printed per decoder setting (mode suppression radius nms, candidates per keypoint n,
shape weight w; everything else the checkpoint's): the RMSE (cm) on the clean scans, the
look-alike ones, the occluded keypoint and the lost rows; the nearest candidate to the
truth (RMS, cm: whether the true place is among the candidates at all); and how many
configurations the search scored (median, max). The run was stopped during nms 0.03 (the
search's configurations grow too fast below 0.04), so the outputs end there.
"""
import pickle, sys, numpy as np, torch
from dataclasses import replace
from semkp.inference import load_model
from semkp.shape.decode import decode_scan, find_candidates
torch.set_num_threads(1)
ck, cache = sys.argv[1:3]
dec = load_model(ck).decoder
rows = pickle.load(open(cache, "rb"))
rows = [r for r in rows if r[0] in ("clean", "drop_keypoint 2 cameras", "row right_lower", "row left_lower")]
D, HOT = 0.12, 1.1
delta = np.zeros((6, 3)); delta[[0, 5], 1] = D; delta[[1, 4], 1] = -D; delta[3, 2] = D
from scipy.spatial import cKDTree
def lookalike(h, p):
    out = h.clone()
    tree = cKDTree(p.numpy())
    for j in range(6):
        if not delta[j].any(): continue
        nearest = torch.from_numpy(tree.query(p.numpy() - delta[j], k=1)[1])
        out[:, j] = torch.maximum(h[:, j], (h[nearest, j] * HOT).clamp(max=1.0))
    return out
inputs = [(k, sc, t, h.float(), p) for k, sc, t, h, p in rows]
inputs += [("look-alike", sc, t, lookalike(h.float(), p), p) for k, sc, t, h, p in rows if k == "clean"]
for nms in (0.08, 0.06, 0.04, 0.03):
    for nc in (6, 10):
        for w in (0.1, 0.3):
            s = replace(dec.settings, nms_radius=nms, n_candidates=nc, weight=w)
            res, orc, ev = {}, {}, []
            for key, scored, truth, h, p in inputs:
                d = decode_scan(h, p, dec.model, s); ev.append(d.evaluated)
                res.setdefault(key, []).extend(list((np.linalg.norm(d.keypoints - truth, axis=1)[scored] * 100) ** 2))
                if key in ("clean", "look-alike"):
                    c = find_candidates(h, p, s)
                    orc.setdefault(key, []).extend([np.linalg.norm(c.positions[j] - truth[j], axis=1).min() * 100 for j in range(6)])
            r = {k: np.sqrt(np.mean(v)) for k, v in res.items()}
            o = {k: np.sqrt(np.mean(np.square(v))) for k, v in orc.items()}
            print(f"nms {nms:g} n {nc} w {w:g}: clean {r['clean']:.3f} look-alike {r['look-alike']:.3f} occ {r['drop_keypoint 2 cameras']:.3f} rows {r['row right_lower']:.2f}/{r['row left_lower']:.2f}  nearest cand clean {o['clean']:.2f} look {o['look-alike']:.2f}  configs med {np.median(ev):.0f} max {np.max(ev)}", flush=True)
