"""Exploration (validation scans only): the local and free-peak heat fits blended, x = (1 - a) x_local + a x_free,
from support_hybrid.py's cached fits (FEATURES.pkl: X, Xfree0.15/0.2/0.25), jointly refined at the checkpoint's tau.

    python experiments/heat_fit/blend.py CKPT FEATURES.pkl
"""
import pickle, sys
import numpy as np
from semkp.inference import load_model
OCC = "drop_keypoint 2 cameras"
ck, fp = sys.argv[1:3]
dec = load_model(ck).decoder; M, tau, rad = dec.model, dec.settings.shape_refine, dec.settings.heat_fit
data = pickle.load(open(fp, "rb"))
print(ck, "radius", rad, "tau", tau, "keys", [k for k in data[0] if k.startswith("X")])
def rmX(fn, t=tau):
    res = {}
    for d in data:
        e = np.linalg.norm(M.map_refine(fn(d), t) - d["truth"], axis=1)[d["scored"]] * 100
        res.setdefault(d["key"], []).extend(list(e**2))
    r = {k: np.sqrt(np.mean(v)) for k, v in res.items()}
    return f"clean {r['clean']:.3f} occ {r[OCC]:.3f} x{r[OCC]/r['clean']:.3f} rows {r['row right_lower']:.2f}/{r['row left_lower']:.2f}"
for fr in (0.15, 0.2, 0.25):
    k = f"Xfree{fr}"
    for a in (0.0, 0.25, 0.5, 0.75, 1.0):
        print(f"free radius {fr} blend {a}", rmX(lambda d, a=a: (1-a)*d["X"] + a*d[k]))
