"""How good is the paper's target-update approximation?  (issue 4)

    python -m semkp.studies.target_update [--scans 6] [--deforms 4] [--points 5000]
                                          [--out experiments/target_update]

Scale and shear change the animal's surface, so its geodesic distances change. The paper
does not recompute them (a heat solve per scan per epoch); it updates them with
    Dg* = Dg + |T p_i - T k_j| - |p_i - k_j|.
On synthetic scans (semkp.synthetic, the default generator at --points points) this
draws scale + both shears with the paper's distributions (semkp.augment.sample_params),
applies them with semkp.augment.apply, recomputes the heat-method geodesics on the
deformed cloud (semkp.geodesic.geodesic_distances, the same method as the labels), and
compares, binned by the recomputed distance to the keypoint:
    |Dg  - Dg_true|   (no update)     and     |Dg* - Dg_true|   (paper's update).
Writes target_update.png, bins.csv and README.md (the table) to --out.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

BINS = np.round(np.arange(0.0, 2.01, 0.1), 2)  # metres of recomputed geodesic distance
DEFORM = {"scale": {"enabled": True}, "shear_sideway": {"enabled": True},
          "shear_forward": {"enabled": True}}


def synthetic_scans(count: int, n_points: int, seed: int = 0):
    """(name, points (n,3) f32, camera (n,), keypoint vertex index (6,)) of `count`
    synthetic animals (cohort 'study' of the default generator)."""
    from hydra import compose, initialize_config_dir
    from scipy.spatial import cKDTree
    from semkp.synthetic.config import parse_config
    from semkp.synthetic.generate import synthesize_scan
    from semkp.synthetic.collection import draw_collection
    conf = Path(__file__).resolve().parents[2] / "conf" / "synthetic"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        cfg = compose(config_name="default", overrides=[f"n_points={n_points}", f"seed={seed}"])
    g = parse_config(cfg)
    coll = draw_collection(g, "study")
    for i in range(count):
        s = synthesize_scan(g, coll, i)
        kpi = cKDTree(s.points).query(s.keypoints)[1]  # keypoints snap to cloud points
        yield s.name, s.points, s.camera, kpi


def run(scans: int, deforms: int, n_points: int, seed: int = 0) -> dict:
    """Pooled (true distance, error without update, error with update) over every point,
    keypoint, scan and deformation; plus the drawn deformations."""
    from semkp.augment import apply, sample_params
    from semkp.geodesic import geodesic_distances
    from semkp.scan import Scan
    rng = np.random.default_rng(seed)
    true, err_plain, err_upd, draws = [], [], [], []
    for name, pts, cam, kpi in synthetic_scans(scans, n_points, seed):
        dg = geodesic_distances(pts, kpi, name=name)
        scan = Scan(points=pts, camera=cam, keypoint_index=kpi, keypoints=pts[kpi],
                    geodesic=dg, name=name)
        for _ in range(deforms):
            p = sample_params(rng, DEFORM, np.unique(cam))
            out, _ = apply(scan, p, None)
            dg_true = geodesic_distances(out.points, kpi, name=name)
            true.append(dg_true.ravel())
            err_plain.append(np.abs(dg - dg_true).ravel())
            err_upd.append(np.abs(out.geodesic - dg_true).ravel())
            draws.append((name, *p.scale.tolist(), p.h_side, p.h_forward))
        print(f"  {name}: {deforms} deformations", flush=True)
    return {"true": np.concatenate(true), "plain": np.concatenate(err_plain),
            "update": np.concatenate(err_upd), "draws": draws}


def bin_table(r: dict) -> list[tuple]:
    """Rows (lo, hi, count, mean |Dg - true|, mean |Dg* - true|) per distance bin."""
    idx = np.digitize(r["true"], BINS) - 1
    rows = []
    for b in range(len(BINS) - 1):  # 20 bins: a table, not a hot path
        sel = idx == b
        if sel.any():
            rows.append((BINS[b], BINS[b + 1], int(sel.sum()), float(r["plain"][sel].mean()),
                         float(r["update"][sel].mean())))
    return rows


def plot(rows: list[tuple], path: Path, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    mid = [(lo + hi) / 2 for lo, hi, *_ in rows]
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    ax.plot(mid, [1000 * r[3] for r in rows], "o-", label=r"$|D_g - D_g^{true}|$ (no update)")
    ax.plot(mid, [1000 * r[4] for r in rows], "s-", label=r"$|D_g^* - D_g^{true}|$ (paper's update)")
    ax.axvspan(0, 0.5, color="0.92", zorder=0, label="within 0.5 m (where the targets live)")
    ax.set_xlabel("recomputed geodesic distance to the keypoint (m)")
    ax.set_ylabel("mean absolute error (mm)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scans", type=int, default=6)
    ap.add_argument("--deforms", type=int, default=4, help="random deformations per scan")
    ap.add_argument("--points", type=int, default=5000, help="points per synthetic scan")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("experiments/target_update"))
    a = ap.parse_args()
    t0 = time.time()
    r = run(a.scans, a.deforms, a.points, a.seed)
    rows = bin_table(r)
    a.out.mkdir(parents=True, exist_ok=True)
    near = r["true"] < 0.5
    summary = {
        "plain_near": float(r["plain"][near].mean()), "update_near": float(r["update"][near].mean()),
        "plain_all": float(r["plain"].mean()), "update_all": float(r["update"].mean()),
    }
    title = (f"{a.scans} synthetic scans x {a.deforms} random scale+shear, {a.points} points, "
             f"6 keypoints")
    plot(rows, a.out / "target_update.png", title)
    with open(a.out / "bins.csv", "w") as f:
        f.write("lo_m,hi_m,count,mean_abs_err_no_update_m,mean_abs_err_update_m\n")
        f.writelines(f"{lo:.1f},{hi:.1f},{n},{p:.6f},{u:.6f}\n" for lo, hi, n, p, u in rows)
    table = "\n".join(f"| {lo:.1f}-{hi:.1f} | {n} | {1000 * p:.1f} | {1000 * u:.1f} |"
                      for lo, hi, n, p, u in rows)
    draws = "\n".join(f"| {d[0]} | {d[1]:.3f} | {d[2]:.3f} | {d[3]:.3f} | {d[4]:+.3f} | {d[5]:+.3f} |"
                      for d in r["draws"])
    (a.out / "README.md").write_text(f"""# How good is the target-update approximation?

`python -m semkp.studies.target_update --scans {a.scans} --deforms {a.deforms} --points {a.points} --seed {a.seed}`
({time.time() - t0:.0f} s on one core of the development machine).

Data: {a.scans} synthetic animals (semkp.synthetic, default generator, cohort `study`,
{a.points} points each, keypoints snapped to the nearest point). Each gets {a.deforms}
random deformations with the paper's distributions: scale diag ~ N(1, 0.1) per axis,
shear sideways and forward with h = tan(theta), theta ~ N(0, pi/20) (`aug` parts
scale, shear_sideway, shear_forward; applied by `semkp.augment.apply`). Ground truth:
heat-method geodesics recomputed on the deformed cloud (`semkp.geodesic.geodesic_distances`,
the same solver as the labels). Errors are pooled over every point, keypoint, scan and
deformation and binned by the recomputed distance to the keypoint.

![errors](target_update.png)

Within 0.5 m of the keypoints: mean |Dg - Dg_true| = {1000 * summary['plain_near']:.1f} mm
without the update, mean |Dg* - Dg_true| = {1000 * summary['update_near']:.1f} mm with it.
Over all distances: {1000 * summary['plain_all']:.1f} mm vs {1000 * summary['update_all']:.1f} mm.
The update is exact for the Euclidean part of the distance; what is left grows with the
distance because a long geodesic bends round the body, and the deformation changes its
path's length differently from the chord's. The targets live near the keypoints: the
paper's exp(-10 d^2) is 0.08 at 0.5 m, and the reference form exp(-(10 d / max d)^2)
is below 0.02 beyond 0.2 max d (about 0.4 m), so the error that matters is the left part.

| recomputed distance (m) | point-keypoint pairs | mean \\|Dg - Dg_true\\| (mm) | mean \\|Dg* - Dg_true\\| (mm) |
|---|---|---|---|
{table}

Numbers: `bins.csv`. Deformations drawn:

| scan | sx | sy | sz | h_side | h_forward |
|---|---|---|---|---|---|
{draws}
""")
    print(f"within 0.5 m: no update {1000 * summary['plain_near']:.1f} mm, update "
          f"{1000 * summary['update_near']:.1f} mm; wrote {a.out}")


if __name__ == "__main__":
    main()
