"""Exploration (validation scans only): how well features of a keypoint's own surroundings
tell an occluded keypoint (its two main cameras dropped) from a clean one, against
fit_peak=hole's count (q8: points within 8 cm over the clean median, over the scan's
median); k: the density within r1 over that of the ring r1..r2; r: the raw ratio of those
counts; cov: the angular coverage. Then the validation RMSE with the free fit where a
feature is below a threshold, and the two fits blended (hole_contrast_kpconv.txt).

    python experiments/heat_fit/hole_contrast_grid.py CKPT FEATURES.pkl   # FEATURES from hole_contrast_features.py
"""
import pickle, sys
import numpy as np
from semkp.inference import load_model
OCC = "drop_keypoint 2 cameras"
ck, fp = sys.argv[1:3]
M = load_model(ck).decoder.model; tau = load_model(ck).decoder.settings.shape_refine
data = pickle.load(open(fp, "rb"))
def auroc(pos, neg):
    v = np.concatenate([pos, neg]); r = v.argsort().argsort() + 1
    return (r[:len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg))
clean = [d for d in data if d["key"] == "clean"]; occ = [d for d in data if d["key"] == OCC]
ref = {k: np.median(np.stack([d[k] for d in clean]), 0).astype(float) for k in data[0] if k.startswith("c") and k != "cov"}
def feat(d, name):
    if name.startswith("q"):  # count over ref over the scan median
        q = d["c"+name[1:]] / ref["c"+name[1:]]; return q / np.median(q)
    if name.startswith("k"):  # contrast inner r1 / annulus r1..r2, per area
        a, b = name[1:].split("_"); ia, ib = d["c"+a], d["c"+b]; ra, rb = int(a)/100, int(b)/100
        return (ia / ra**2 + 0.5/ra**2) / ((ib - ia) / (rb**2 - ra**2) + 0.5/ra**2)
    if name.startswith("r"):  # inner count over annulus count, raw
        a, b = name[1:].split("_"); return (d["c"+a] + 1.0) / (d["c"+b] + 1.0)
    return d[name]
names = ["q8", "q5", "k3_10", "k4_12", "k5_15", "k4_20", "k6_20", "k8_20", "r4_12", "r8_20", "cov"]
for n in names:
    neg = np.concatenate([feat(d, n) for d in clean])
    pos = np.array([feat(d, n)[np.flatnonzero(d["scored"])[0]] for d in occ])
    neg_other = np.concatenate([np.delete(feat(d, n), np.flatnonzero(d["scored"])[0]) for d in occ])
    print(f"{n:7s} AUROC occ<clean {1-auroc(pos, neg):.3f}  med clean {np.median(neg):.3f} occ {np.median(pos):.3f}")
# hybrid grid: free where feature < t
def rm(sel):
    res = {}
    for d in data:
        h = sel(d); X = np.where(h[:, None], d["Xf"], d["X"])
        e = np.linalg.norm(M.map_refine(X, tau) - d["truth"], axis=1)[d["scored"]] * 100
        res.setdefault(d["key"], []).extend(list(e**2)); res.setdefault(d["key"]+"#sw", []).extend(list(h[d["scored"]]))
    r = {k: (np.sqrt(np.mean(v)) if "#" not in k else np.mean(v)) for k, v in res.items()}
    return f"clean {r['clean']:.3f} occ {r[OCC]:.3f} x{r[OCC]/r['clean']:.3f} rows {r['row right_lower']:.2f}/{r['row left_lower']:.2f} switched clean {100*r['clean#sw']:.1f}% occ {100*r[OCC+'#sw']:.1f}%"
print("local      ", rm(lambda d: np.zeros(6, bool)))
print("free       ", rm(lambda d: np.ones(6, bool)))
for n, ts in [("q8", (0.5,)), ("k4_12", (0.2, 0.3, 0.5)), ("k5_15", (0.2, 0.3, 0.5)), ("k6_20", (0.2, 0.3, 0.5)), ("r4_12", (0.05, 0.1, 0.15)), ("cov", (0.4, 0.6, 0.8))]:
    for t in ts:
        print(f"{n} < {t:<5g}", rm(lambda d, n=n, t=t: feat(d, n) < t))
print("--- blends")
def rmX(fn):
    res = {}
    for d in data:
        X = fn(d)
        e = np.linalg.norm(M.map_refine(X, tau) - d["truth"], axis=1)[d["scored"]] * 100
        res.setdefault(d["key"], []).extend(list(e**2))
    r = {k: np.sqrt(np.mean(v)) for k, v in res.items()}
    return f"clean {r['clean']:.3f} occ {r[OCC]:.3f} x{r[OCC]/r['clean']:.3f} rows {r['row right_lower']:.2f}/{r['row left_lower']:.2f}"
for a in (0.25, 0.5, 0.75):
    print(f"blend {a}", rmX(lambda d, a=a: (1-a)*d["X"] + a*d["Xf"]))
# blend weighted by q8: a = clip((1 - q)/ (1 - t0), 0, 1)
for lo, hi in ((0.3, 0.7), (0.4, 0.8), (0.5, 1.0), (0.3, 1.0)):
    def f(d, lo=lo, hi=hi):
        a = np.clip((hi - feat(d, "q8")) / (hi - lo), 0, 1)[:, None]
        return (1-a)*d["X"] + a*d["Xf"]
    print(f"q8 ramp {lo}-{hi}", rmX(f))
