"""How much of what the heat offers the shape decoder takes, on the transfer collections.

    python experiments/shape_decoder/headroom.py CKPT [weights=0,0.1,0.3,1] [hinge=6,10,13]
        [missing=0.05] [refine=0.001] [cache=FILE.pkl] [preset=v4] [scans=24] [mirror=1]
        [n_candidates=6 ...]

The network runs once per scan (as semkp.transfer scores it: the same input rows); each
scan's heat modes (semkp.shape.decode.find_candidates, the checkpoint's own settings)
are then decoded several ways, and per collection it prints the RMSE (cm) of:
- refined: each keypoint's first mode (its refined argmax);
- shape: the checkpoint's decoder (its chosen weight and placement heat);
- oracle: for each keypoint the mode nearest the truth (the best any choice among
  these candidates could do: the room left to the search and the energy);
- w=W: the decoder at another weight (the checkpoint's placement heat, or `missing=`);
- hinge d0 / w: the shape term charged only past d0, weight * max(0, d2 - d0) / 2
  (plausible animals decoded by heat alone, only implausible ones pulled);
- refine=T: the checkpoint's decoder with the joint refinement at variance T (m^2,
  DecoderSettings.shape_refine).
The last lines pool the 20 out-of-distribution collections: mean RMSE, sets better
than refined, largest ratio to the in-distribution collection, share > 10 cm off, and
each variant against the stored decoder paired over the same scans (semkp.transfer.paired:
sets better / worse beyond the 95 % bootstrap interval; the sets that are, listed after).
`mirror=1`: each scan's heat is the average of its own and that of the scan mirrored in
x about its mean x (channels relabelled by the flip permutation): mirror test-time
augmentation. `cache=` keeps the candidates (a pickle) so that a second run skips the network. Any
field of semkp.shape.DecoderSettings given (n_candidates=, min_relative_heat=,
top_points=, nms_radius=) replaces the checkpoint's when the candidates are found: how
much more an oracle could take from more modes.
"""
from __future__ import annotations

import pickle
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch


class Hinge:
    """A ShapeModel whose d2 is max(0, d2 - d0): the decoder's search sees only this."""

    def __init__(self, model, d0: float):
        self.model, self.d0 = model, float(d0)
        self.m = model.m

    def d2(self, X, pattern=0):
        return np.maximum(0.0, self.model.d2(X, pattern) - self.d0)

    def place_missing(self, X, j):
        return self.model.place_missing(X, j)


def candidates(ckpt: str, preset: str, n: int, overrides: dict, mirror: bool = False) -> dict:
    """{model, settings, scans: {collection: [(Candidates, truth (m, 3) m)]}}."""
    from semkp.data import ScanDataset, find_scans
    from semkp.inference import input_rows, load_model
    from semkp.models.mirror import network_heat
    from semkp.shape.decode import find_candidates
    from semkp.transfer.collections import pick
    from semkp.transfer.run import ensure_collections
    p = load_model(ckpt)
    if p.decoder is None:
        raise SystemExit(f"{ckpt}: no shape decoder in this checkpoint (python -m semkp.shape)")
    settings = replace(p.decoder.settings, **overrides).check()
    out = {"model": p.decoder.model, "settings": settings, "scans": {}}
    for name, folder in ensure_collections(pick("all"), preset, n, None, 1).items():
        files = find_scans(folder)
        ds = ScanDataset(files, target=p.meta.get("target") or {}, schema=p.schema)
        rows = []
        for i in range(len(ds)):
            item = ds[i]
            sel = input_rows(item["points"].shape[0], item["name"], p.n_points, p.min_points, 0, files[i])
            pts = torch.from_numpy(item["points"][sel]).to(p.device)
            with torch.inference_mode():   # as inference computes it (semkp.models.mirror)
                heat = network_heat(p.net, pts[None], None, p.schema.flip_permutation, mirror)[0].float().cpu()
            rows.append((find_candidates(heat, pts.float().cpu(), out["settings"]),
                         np.asarray(item["keypoints"], np.float64)))
        out["scans"][name] = rows
        print(f"  {name}: {len(rows)} scans", file=sys.stderr, flush=True)
    return out


def decode_all(d: dict, variants: dict) -> dict:
    """{(collection, variant): errors (S, m) cm}."""
    from semkp.shape.decode import search
    res = {}
    for fac, scans in d["scans"].items():
        truth = np.stack([t for _, t in scans])
        for name, v in variants.items():
            if name == "refined":
                X = np.stack([np.stack([p[0] for p in c.positions]) for c, _ in scans])
            elif name == "oracle":
                X = np.stack([np.stack([p[np.argmin(np.linalg.norm(p - t[j], axis=1))]
                                        for j, p in enumerate(c.positions)]) for c, t in scans])
            else:
                model, s = v
                X = np.stack([search(c, model, s).keypoints for c, _ in scans])
            res[(fac, name)] = np.linalg.norm(X - truth, axis=-1) * 100.0
    return res


def main(argv) -> int:
    args = dict(a.split("=", 1) for a in argv[1:])
    ckpt = argv[0]
    cache = Path(args["cache"]) if args.get("cache") else None
    if cache is not None and cache.is_file():
        d = pickle.loads(cache.read_bytes())
    else:
        from dataclasses import fields
        from semkp.shape import DecoderSettings
        types = {f.name: f.type for f in fields(DecoderSettings)}
        over = {k: (int(v) if types[k] in ("int", int) else float(v)) for k, v in args.items()
                if k in types and k not in ("weight", "missing_heat")}
        d = candidates(ckpt, args.get("preset", "v4"), int(args.get("scans", 24)), over,
                       mirror=args.get("mirror", "0") == "1")
        if cache is not None:
            cache.write_bytes(pickle.dumps(d))
    model, S = d["model"], d["settings"]
    variants = {"refined": None, "shape": (model, S), "oracle": None}
    mh = float(args.get("missing", S.missing_heat))
    for w in [float(x) for x in args.get("weights", "0.1,0.3,1").split(",") if x]:
        variants[f"w={w:g}"] = (model, replace(S, weight=w, missing_heat=mh))
    for t in [float(x) for x in args.get("refine", "").split(",") if x]:
        variants[f"refine={t:g}"] = (model, replace(S, shape_refine=t))
    for d0 in [float(x) for x in args.get("hinge", "").split(",") if x]:
        for w in (0.1, 0.3, 1.0):
            variants[f"hinge {d0:g}/{w:g}"] = (Hinge(model, d0), replace(S, weight=w))
    res = decode_all(d, variants)
    facs = list(d["scans"])
    ood = [f for f in facs if f != "in_distribution"]
    r = lambda f, n: float(np.sqrt(np.mean(res[(f, n)] ** 2)))
    heavy = [f for f in ood if np.mean(res[(f, "refined")] > 10) >= 0.05]
    print(f"checkpoint {ckpt}: weight {S.weight:g}, placement heat {S.missing_heat:g}, floor "
          f"{model.floor:.4f}; candidates: {S.n_candidates} modes, {S.nms_radius:g} m apart, "
          f">= {S.min_relative_heat:g} of the peak, among the {S.top_points} hottest points")
    names = list(variants)
    print("| collection | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for f in facs:
        print(f"| {f} | " + " | ".join(f"{r(f, n):.2f}" for n in names) + " |")
    pooled = {
        "mean over OOD": lambda n: f"{np.mean([r(f, n) for f in ood]):.3f}",
        "OOD sets better than refined": lambda n: str(sum(r(f, n) < r(f, 'refined') for f in ood)),
        "largest ratio": lambda n: f"{max(r(f, n) for f in ood) / r('in_distribution', n):.3f}",
        "OOD > 10 cm": lambda n: f"{np.mean([np.mean(res[(f, n)] > 10) for f in ood]) * 100:.2f} %",
        "OOD sets where refined has >= 5 % > 10 cm: halved": lambda n: (
            f"{sum(np.mean(res[(f, n)] > 10) <= np.mean(res[(f, 'refined')] > 10) / 2 for f in heavy)} of {len(heavy)}"),
    }
    from semkp.transfer.paired import paired_difference, tally
    pairs = {n: {f: paired_difference(res[(f, "shape")], res[(f, n)]) for f in ood} for n in names}
    vs_shape = {n: tally(list(pairs[n].values())) for n in names}
    pooled["OOD sets better / worse than shape, paired 95 %"] = lambda n: (
        f"{vs_shape[n]['better']} / {vs_shape[n]['worse']}")
    for label, fn in pooled.items():
        print(f"| **{label}** | " + " | ".join(fn(n) for n in names) + " |")
    for n in names[3:]:   # the decoder's variants: where one differs from it beyond the noise
        for f, pd in pairs[n].items():
            if pd["verdict"] != "unresolved":
                print(f"  {n} vs shape on {f}: {pd['diff_cm']:+.2f} cm "
                      f"[{pd['low_cm']:+.2f}, {pd['high_cm']:+.2f}] {pd['verdict']}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
