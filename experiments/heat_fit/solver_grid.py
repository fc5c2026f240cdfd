import sys, pickle, numpy as np, torch, time, importlib.util
from dataclasses import replace
from semkp.inference import load_model
from semkp.shape.decode import find_candidates, search
import semkp.shape.heat_fit as new
spec = importlib.util.spec_from_file_location("old_fit", "/work/wt8/semkp/inference/heat_fit.py"); old = importlib.util.module_from_spec(spec); spec.loader.exec_module(old)
torch.set_num_threads(1)
ck, cache = sys.argv[1], sys.argv[2]
pred = load_model(ck); dec = pred.decoder; s = dec.settings
s0 = replace(s, shape_refine=0.0, heat_fit=0.0)
rows = pickle.load(open(cache, "rb"))
rows = [r for r in rows if r[0] in ("clean", "drop_keypoint 2 cameras", "row right_lower", "row left_lower")]
data = []
for key, scored, truth, heat, pts in rows:
    h = heat.float(); c = find_candidates(h, pts, s0); d = search(c, dec.model, s0)
    data.append((key, scored, truth, h, pts, d.keypoints))
def score(fn):
    res = {}
    for key, scored, truth, h, pts, O in data:
        X = fn(h, pts, O)
        e = np.linalg.norm(X - truth, axis=1)[scored] * 100
        res.setdefault(key, []).extend(list(e**2))
    return " ".join(f"{k[:8]}={np.sqrt(np.mean(v)):.3f}" for k, v in res.items())
for R in (0.15, 0.2, 0.25):
    for name, f in (("gn", lambda h, p, O: old.fit_keypoints(h[None], p[None], torch.from_numpy(O)[None], R)[0].numpy()),
                    ("lm", lambda h, p, O: new.fit_keypoints(h[None], p[None], torch.from_numpy(O)[None], R)[0].numpy()),
                    ("lm_plane", lambda h, p, O: new.fit_keypoints(h[None], p[None], torch.from_numpy(O)[None], R, plane=True)[0].numpy())):
        cache_X = {}
        for tau in (0.0, 2e-4, 5e-4, 1e-3):
            print(R, name, tau, score(lambda h, p, O: dec.model.map_refine(cache_X.setdefault(id(O), f(h, p, O)), tau)), flush=True)
