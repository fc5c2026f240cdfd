import sys, pickle, numpy as np, torch
from dataclasses import replace
from semkp.inference import load_model
from semkp.shape.decode import find_candidates, search
ck, cache = sys.argv[1], sys.argv[2]
pred = load_model(ck); dec = pred.decoder; s = dec.settings
rows = pickle.load(open(cache, "rb"))
cleanmap = {}
out = {"clean": [], "occ": []}
for key, scored, truth, heat, pts in rows:
    if key not in ("clean", "drop_keypoint 2 cameras"): continue
    h = heat.float(); p = pts
    c = find_candidates(h, p, s); d = search(c, dec.model, s)
    P = p.double().numpy()
    for j in np.flatnonzero(scored):
        dn = np.sqrt(((P - truth[j])**2).sum(1)).min()*100
        e = np.linalg.norm(d.keypoints[j]-truth[j])*100
        orc = min(np.linalg.norm(c.positions[j]-truth[j],axis=1))*100
        cnt = int((((P - d.keypoints[j])**2).sum(1) < 0.05**2).sum())
        cnt_t = int((((P - truth[j])**2).sum(1) < 0.05**2).sum())
        out["clean" if key=="clean" else "occ"].append((j, e, dn, orc, cnt, cnt_t, len(c.positions[j])))
for k, v in out.items():
    a = np.array(v)
    print(k, len(a), "rmse %.2f  near-pt floor rmse %.2f  oracle cand %.2f  cnt@pred med %.0f  cnt@truth med %.0f  ncand %.2f" % (
        np.sqrt((a[:,1]**2).mean()), np.sqrt((a[:,2]**2).mean()), np.sqrt((a[:,3]**2).mean()), np.median(a[:,4]), np.median(a[:,5]), a[:,6].mean()))
    for j in range(6):
        b = a[a[:,0]==j]
        if len(b): print("  kp", j, "rmse %.2f floor %.2f oracle %.2f cnt@pred %.0f cnt@truth %.0f" % (np.sqrt((b[:,1]**2).mean()), np.sqrt((b[:,2]**2).mean()), np.sqrt((b[:,3]**2).mean()), np.median(b[:,4]), np.median(b[:,5])))
