"""Why mirror averaging helps: refined RMSE (cm) of one checkpoint on one transfer
collection (preset=default, 24 scans) under several looks at each scan.

    .venv/bin/python experiments/shape_decoder/why_mirror.py CKPT in_distribution

single: the scan as is; mirror_only: the mirrored scan's pass alone (relabelled);
avg_mirror: their heats averaged (semkp.models.mirror); sub8192: one seeded subset of
8192 points (the training point count); avg_two_sub: two such subsets' keypoints
averaged; avg_single_rerun: the same pass twice (the network is deterministic);
signed_dx: the single pass's mean x error per keypoint (a left/right bias would show).
"""
import sys, numpy as np, torch
from semkp.data import ScanDataset, find_scans
from semkp.inference import input_rows, load_model
from semkp.inference.keypoints import extract_keypoints
from semkp.models.mirror import mirror_points
from semkp.transfer.collections import pick
from semkp.transfer.run import ensure_collections
torch.set_num_threads(1)
ckpt, fac = sys.argv[1], sys.argv[2]
p = load_model(ckpt)
folder = ensure_collections([f for f in pick("all") if f.name == fac], "default", 24, None, 1)[fac]
files = find_scans(folder)
ds = ScanDataset(files, target=p.meta.get("target") or {}, schema=p.schema)
perm = torch.as_tensor(p.schema.flip_permutation)
def heat(x):
    with torch.inference_mode():
        return p.net(x[None], None)[0]
def mirror(x):  # one cloud (n, 3), as inference mirrors it
    return mirror_points(x[None])[0]
res = {k: [] for k in ("single", "mirror_only", "avg_mirror", "sub8192", "avg_two_sub", "avg_single_rerun", "signed_dx")}
for i in range(len(ds)):
    it = ds[i]
    sel = input_rows(it["points"].shape[0], it["name"], p.n_points, p.min_points, 0, files[i])
    x = torch.from_numpy(it["points"][sel])
    kp = np.asarray(it["keypoints"])
    def err(h, pts):
        k = extract_keypoints(h[None], pts[None], "refined", 0.03)[0].numpy()
        return np.linalg.norm(k - kp, axis=1) * 100, k
    h0 = heat(x); hm = heat(mirror(x))[:, perm]
    e0, k0 = err(h0, x); res["single"].append(e0)
    res["signed_dx"].append((k0 - kp)[:, 0] * 100)
    res["mirror_only"].append(err(hm, x)[0])
    res["avg_mirror"].append(err(0.5 * (h0 + hm), x)[0])
    res["avg_single_rerun"].append(err(0.5 * (h0 + heat(x)), x)[0])
    rng = np.random.default_rng(i)
    r1 = torch.from_numpy(np.sort(rng.choice(len(x), 8192, replace=False)))
    r2 = torch.from_numpy(np.sort(rng.choice(len(x), 8192, replace=False)))
    res["sub8192"].append(err(heat(x[r1]), x[r1])[0])
    # two subsets: average heat on the union is awkward: take the mean of the two keypoints
    k1 = extract_keypoints(heat(x[r1])[None], x[r1][None], "refined", 0.03)[0].numpy()
    k2 = extract_keypoints(heat(x[r2])[None], x[r2][None], "refined", 0.03)[0].numpy()
    res["avg_two_sub"].append(np.linalg.norm(0.5 * (k1 + k2) - kp, axis=1) * 100)
for k, v in res.items():
    v = np.stack(v)
    if k == "signed_dx":
        print(f"{k}: mean signed x error per keypoint (cm) {np.round(v.mean(0), 2)}")
    else:
        print(f"{k}: RMSE {np.sqrt(np.mean(v**2)):.2f} cm; per keypoint {np.round(np.sqrt(np.mean(v**2, 0)), 2)}")
