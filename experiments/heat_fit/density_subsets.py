"""Exploration (validation scans only): the bundled PointNet++'s heat on all points against the
heat averaged over subsets at the training density (8192 points per pass, every point covered),
decoded the same way, on the clean and occluded inputs.

    python experiments/heat_fit/density_subsets.py CKPT CACHE.pkl [SIZE] [REPEATS]
"""
import pickle, sys, time, numpy as np, torch
from semkp.inference import load_model
torch.set_num_threads(1)
pred = load_model(sys.argv[1])
rows = pickle.load(open(sys.argv[2], "rb"))
size = int(sys.argv[3]) if len(sys.argv) > 3 else 8192
reps = int(sys.argv[4]) if len(sys.argv) > 4 else 1
OCC = "drop_keypoint 2 cameras"
res = {"full": {}, f"sub{size}x{reps}": {}}
t0 = time.time()
for i, (key, scored, truth, heat, pts) in enumerate(rows):
    if key not in ("clean", OCC):
        continue
    P = pts.numpy().astype(np.float32); n = len(P)
    x = torch.from_numpy(P)[None]
    h_full = heat.float()[None]                     # the cached (mirror-averaged) heat on all points
    total = np.zeros(heat.shape, np.float64); cnt = np.zeros(n)
    rng = np.random.default_rng(i)
    for r in range(reps):
        perm = rng.permutation(n)
        nch = int(np.ceil(n / size))
        for c in range(nch):
            idx = np.take(perm, np.arange(c * size, (c + 1) * size), mode="wrap")
            idx = np.unique(idx)
            hs = pred.heat(torch.from_numpy(P[idx])[None])[0].float().numpy()
            total[idx] += hs; cnt[idx] += 1
    h_sub = torch.from_numpy((total / cnt[:, None]).astype(np.float32))[None]
    for lab, h in (("full", h_full), (f"sub{size}x{reps}", h_sub)):
        kp = pred.keypoints_of(h, x)["keypoints"]
        e = np.linalg.norm(kp - truth, axis=1)[scored] * 100
        res[lab].setdefault(key, []).extend(list(e ** 2))
    if i % 40 == 0:
        print(i, f"{time.time() - t0:.0f}s", flush=True)
for lab, r in res.items():
    rr = {k: np.sqrt(np.mean(v)) for k, v in r.items()}
    print(f"{lab:14s} clean {rr['clean']:.3f}  occluded {rr[OCC]:.3f}  x{rr[OCC] / rr['clean']:.3f}")
