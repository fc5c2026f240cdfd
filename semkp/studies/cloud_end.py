"""Does a model's leg-top answer depend on where the cloud happens to end?

    python -m semkp.studies.cloud_end CKPT [CKPT ...] [--scans 34] [--out DIR]

A real merged scan ends a few cm below the leg tops, and where exactly depends on the
rig's build and the animal's height; a real scan also holds a few strays far below.
A model that has learned "leg tops are the lowest points" moves a leg top by tens of
cm when 0.4 % strays appear. This study scores each checkpoint's leg tops on the test
collection of the default generator (the first --scans scans) under:

- where the cameras stop seeing: the same animals with the lower camera rows built
  5 cm higher or 5 cm lower (the real cause: camera placement; `rig.lower_z`), so the
  cloud ends about 5 cm higher or lower on the legs;
- cuts: every point more than 0, 2.5 or 5 cm below the leg tops removed
  (semkp.robustness.faults.cut_below);
- strays added below and beside the body like a real scan's (0.2, 0.4, 1 % of the
  points; semkp.robustness.faults.add_strays).

Writes DIR/README.md (the table) and DIR/cloud_end.json. Errors are against the
annotated keypoints; RMSE over the four leg tops of every scan, in cm.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

LOWER_ROW_SHIFTS = (0.05, -0.05)       # m: lower rows built higher / lower
CUTS = (0.0, 0.025, 0.05)              # m below the mean leg-top height
STRAYS = (0.002, 0.004, 0.01)          # share of the points added


def _variant_scans(g, shift: float, n: int, attempts: list[int] | None = None) -> list:
    """Scans 0..n-1 of the test collection with the lower rows moved up by `shift` m,
    as (semkp.scan.Scan, attempt, keypoint gap m). With `attempts` each scan renders
    the same animal as that attempt of the unshifted collection (the collection's
    draws do not depend on lower_z's value), so conditions are paired: an animal whose
    leg tops the moved rows no longer see keeps its annotation on the nearest point."""
    from joblib import Parallel, delayed

    from semkp.synthetic.config import parse_config
    d = g.to_dict()
    d["rig"]["lower_z"] = d["rig"]["lower_z"] + shift
    gv = parse_config(d)
    return Parallel(n_jobs=2)(delayed(_one_scan)(gv, i, None if attempts is None else attempts[i])
                              for i in range(n))


def _one_scan(g, i: int, attempt: int | None):
    from semkp.scan import Scan
    from semkp.synthetic import draw_collection, synthesize_scan
    from semkp.synthetic.generate import draw_animal, render_animal, scan_name
    coll = draw_collection(g, "test")
    if attempt is None:
        s = synthesize_scan(g, coll, i)
    else:
        p, rng = draw_animal(g, coll, i, attempt)
        s = render_animal(g, coll, p, rng, scan_name("test", i), i)
        s.attempt = attempt
    d = np.linalg.norm(s.points[None].astype(np.float64) - s.keypoints[:, None], axis=2)
    scan = Scan(points=s.points, camera=s.camera, keypoint_index=d.argmin(axis=1),
                keypoints=s.keypoints.astype(np.float32), name=s.name)
    return scan, s.attempt, float(s.dense_snap.max())


def leg_errors_cm(predictor, scan, legs: np.ndarray) -> dict:
    """Per method, the (4,) leg-top errors (cm) and the (2,) hip/neck errors of one scan."""
    import torch

    from semkp.inference.keypoints import extract_keypoints
    from semkp.inference import input_rows
    rows = input_rows(len(scan.points), scan.name, predictor.n_points, predictor.min_points)
    x = torch.from_numpy(np.ascontiguousarray(scan.points[rows], np.float32))[None]
    with torch.inference_mode():
        h = predictor.net(x.to(predictor.device), None)
        out = {}
        for method in ("argmax", "refined"):  # the study's two columns (it predates semkp.shape)
            kp = extract_keypoints(h, x.to(predictor.device), method)[0].cpu().numpy()
            err = 100 * np.linalg.norm(kp - scan.keypoints, axis=1)
            out[method] = err
    return out


def _rmse(errs: list[np.ndarray], idx) -> float:
    e = np.stack(errs)[:, idx]
    return float(np.sqrt(np.mean(e ** 2)))


def run(ckpts: list[str], n: int, out: Path) -> dict:
    from semkp.robustness.faults import add_strays, cut_below, leg_indices
    from semkp.inference import load_model
    from semkp.scan_stats import leg_top_height, KeypointRoles
    from semkp.scan import CATTLE
    from semkp.synthetic import load_preset

    t0 = time.time()
    g = load_preset("default")
    legs = leg_indices(CATTLE)
    other = np.setdiff1d(np.arange(CATTLE.m), legs)
    roles = KeypointRoles.of(CATTLE)
    first = _variant_scans(g, 0.0, n)
    base = [s for s, _, _ in first]
    attempts = [a for _, a, _ in first]
    conditions = [("as built", base)]
    gaps = {"as built": float(np.max([gap for _, _, gap in first]))}
    for shift in LOWER_ROW_SHIFTS:
        word = "higher" if shift > 0 else "lower"
        name = f"lower rows {abs(shift) * 100:.0f} cm {word}"
        moved = _variant_scans(g, shift, n, attempts)
        conditions.append((name, [s for s, _, _ in moved]))
        gaps[name] = float(np.max([gap for _, _, gap in moved]))
    for depth in CUTS:
        conditions.append((f"cut {depth * 100:.1f} cm below the leg tops",
                           [cut_below(s, depth) for s in base]))
    for frac in STRAYS:
        conditions.append((f"strays {frac * 100:.1f} %",
                           [add_strays(s, frac, np.random.default_rng([7, i]))
                            for i, s in enumerate(base)]))
    results = {"scans": n, "conditions": [], "checkpoints": ckpts}
    for name, scans in conditions:
        ends = [leg_top_height(s.keypoints.astype(np.float64), roles)
                - float(np.percentile(s.points[:, 2], 1)) for s in scans]
        results["conditions"].append({"condition": name,
                                      "legtop_minus_p1z_cm": 100 * float(np.mean(ends)),
                                      "max_keypoint_gap_cm": 100 * gaps.get(name, 0.0)})
    for ck in ckpts:
        pred = load_model(ck)
        for row, (name, scans) in zip(results["conditions"], conditions):
            errs = [leg_errors_cm(pred, s, legs) for s in scans]
            row[ck] = {m: {"legs_rmse_cm": _rmse([e[m] for e in errs], legs),
                           "hip_neck_rmse_cm": _rmse([e[m] for e in errs], other)}
                       for m in ("argmax", "refined")}
    results["seconds"] = time.time() - t0
    out.mkdir(parents=True, exist_ok=True)
    (out / "cloud_end.json").write_text(json.dumps(results, indent=1))
    (out / "README.md").write_text(markdown(results))
    return results


def markdown(r: dict) -> str:
    lines = ["# Robustness to where the cloud ends", "",
             f"`python -m semkp.studies.cloud_end` on the first {r['scans']} scans of the "
             "default generator's test collection; leg-top RMSE in cm (refined / argmax), "
             "the change against 'as built' in brackets. The largest keypoint gap is the farthest a "
             "true keypoint lies from the seen surface (an annotation off by as much). Took "
             f"{r['seconds'] / 60:.1f} min.", ""]
    for ck in r["checkpoints"]:
        base = r["conditions"][0][ck]
        lines += [f"## {ck}", "",
                  "| condition | leg top - 1st pct of z (cm) | largest keypoint gap (cm) | leg tops refined | leg tops argmax | hip/neck refined |",
                  "|---|---|---|---|---|---|"]
        for c in r["conditions"]:
            v = c[ck]
            d = lambda m: v[m]["legs_rmse_cm"] - base[m]["legs_rmse_cm"]
            lines.append(f"| {c['condition']} | {c['legtop_minus_p1z_cm']:.1f} | "
                         f"{c['max_keypoint_gap_cm']:.1f} | "
                         f"{v['refined']['legs_rmse_cm']:.2f} ({d('refined'):+.2f}) | "
                         f"{v['argmax']['legs_rmse_cm']:.2f} ({d('argmax'):+.2f}) | "
                         f"{v['refined']['hip_neck_rmse_cm']:.2f} |")
        worst = max(abs(c[ck]["refined"]["legs_rmse_cm"] - base["refined"]["legs_rmse_cm"])
                    for c in r["conditions"])
        lines += ["", f"Largest change of the leg-top RMSE (refined): {worst:.2f} cm "
                  "(the goal: <= 1 cm).", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ckpts", nargs="+")
    ap.add_argument("--scans", type=int, default=34)
    ap.add_argument("--out", default="experiments/cloud_end")
    a = ap.parse_args(argv)
    r = run(a.ckpts, a.scans, Path(a.out))
    print(markdown(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
