import sys, pickle, numpy as np, torch, time
from dataclasses import replace
from semkp.inference import load_model
from semkp.shape.heat_fit import fit_keypoints
from semkp.shape.decode import find_candidates, search
torch.set_num_threads(1)
ck, cache = sys.argv[1], sys.argv[2]
pred = load_model(ck); dec = pred.decoder; s = dec.settings
s0 = replace(s, shape_refine=0.0)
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
    return {k[:12]: round(float(np.sqrt(np.mean(v))), 3) for k, v in res.items()}
print("now", score(lambda h, p, O: dec.model.map_refine(O, s.shape_refine)))
for R in (0.1, 0.15, 0.2, 0.25, 0.3):
    for lo in (0.1, 0.2, 0.4):
        for f in (0.01, 0.02, 0.05):
            def fn(h, p, O, tau):
                X = fit_keypoints(h[None], p[None], torch.from_numpy(O).float()[None], R, lo, f)[0].double().numpy()
                return dec.model.map_refine(X, tau)
            t = time.time()
            a = score(lambda h, p, O: fn(h, p, O, 0.0)); b = score(lambda h, p, O: fn(h, p, O, s.shape_refine))
            print(R, lo, f, "fit", a, "fit+map", b, "%.1fs" % (time.time() - t), flush=True)
