"""Cache validation inputs (clean + occlusions) with heat and points: for support features."""
import sys, pickle, torch
sys.path.insert(0, "/work/main/experiments/shape_decoder")
torch.set_num_threads(1)
from semkp.inference import load_model
from validation_occlusions import inputs, setup
ck, out = sys.argv[1], sys.argv[2]
pred = load_model(ck)
opt, faults, files, keys = setup(pred)
rows = []
for key, scored, truth, heat, pts in inputs(pred, opt, faults, files):
    rows.append((key, scored, truth, heat.half(), pts))
pickle.dump(rows, open(out, "wb"))
print(len(rows), "inputs")
