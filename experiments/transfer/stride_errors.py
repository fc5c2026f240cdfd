"""Exploration: where the keypoint errors on stride_long point. Per keypoint, the mean and
RMS of the signed error along x (across the race), y (along it, + toward the rump) and z,
in distribution and on stride_long, refined and decoded; and the correlation of the right
hind leg top's y error with the true hind-to-fore leg-top spacing.

    python experiments/transfer/stride_errors.py CKPT|pretrained
"""
import sys, numpy as np, torch
from semkp.transfer.collections import BY_NAME
from semkp.transfer.run import ensure_collections
from semkp.data import ScanDataset, find_scans
from semkp.inference import load_model, input_rows
from semkp.inference.evaluate import item_metrics
torch.set_num_threads(1)
ck = sys.argv[1]
p = load_model(ck, "cpu", mirror=True)
fs = [BY_NAME[n] for n in ("in_distribution", "stride_long")]
folders = ensure_collections(fs, "default", 24, None, 1)
names = list(p.schema.names)
for f in fs:
    files = find_scans(folders[f.name])
    ds = ScanDataset(files, target=p.meta.get("target") or {}, schema=p.schema)
    d = {"refined": [], "shape": []}; truth = []
    for i in range(len(ds)):
        it = ds[i]
        sel = input_rows(it["points"].shape[0], it["name"], p.n_points, p.min_points, 0, files[i])
        r = item_metrics(p, it, sel)
        for m in d: d[m].append(r["predicted"][m] - it["keypoints"])
        truth.append(it["keypoints"])
    truth = np.stack(truth)
    sp = (truth[:, 0, 1] - truth[:, 1, 1]) * 100  # right hind minus right fore, cm
    print(f"== {f.name}: right hind-fore leg-top spacing along y (truth) mean {sp.mean():.1f} cm, sd {sp.std():.1f}")
    for m in d:
        e = np.stack(d[m]) * 100
        print(f"  {m}: mean signed error (x, y, z) cm and RMS per axis")
        for j, n in enumerate(names):
            print(f"    {n:16s} mean {np.round(e[:, j].mean(0), 1)}  rms {np.round(np.sqrt((e[:, j]**2).mean(0)), 1)}")
    # per scan, hind leg error y vs the true hind-fore spacing
    e = np.stack(d["shape"]) * 100
    print("  shape: corr(right hind y error, true right hind-fore y spacing) %.2f" % np.corrcoef(e[:, 0, 1], sp)[0, 1])
