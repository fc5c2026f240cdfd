"""How far past the animal's midline the side cameras' points lie, per camera row.

    python experiments/synthetic/past_midline.py [COHORT_DIR] [limit=30]

COHORT_DIR: a cohort in the original layout (clouds/*.ply with camera labels,
annotations/*.csv); default: today's default data set's test cohort in the synthetic
cache. The midline is the one the own-side share uses (semkp.scan_stats.midline_x:
the line through the mid-points of the fore and hind leg-top pairs). Prints, for the lower and
the upper rows, the share of their points past it, how far past (cm) and at what z (m).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from semkp import io
from semkp.scan import CATTLE
from semkp.scan_stats import CameraLayout, KeypointRoles, midline_x


def default_cohort() -> Path:
    from semkp.synthetic import ensure_synthetic
    from semkp.synthetic.config import load_preset
    return ensure_synthetic(load_preset("default").to_dict()) / "test"


def main(argv) -> int:
    args = [a for a in argv if "=" not in a]
    opts = dict(a.split("=", 1) for a in argv if "=" in a)
    root = Path(args[0]) if args else default_cohort()
    limit = int(opts.get("limit", 30))
    roles, layout = KeypointRoles.of(CATTLE), CameraLayout.default()
    past = {0: [], 1: []}
    total = {0: 0, 1: 0}
    plys = sorted((root / io.CLOUDS).glob("*.ply"))[:limit]
    for ply in plys:
        cloud = io.read_ply(ply)
        kp = io.read_annotations(root / io.ANNOTATIONS / f"{ply.stem}.csv", CATTLE.m)
        P, cam = cloud["points"], cloud["camera"]
        known = np.isin(cam, layout.ids)
        side = np.zeros(len(cam), np.int64)
        side[known] = layout.side(cam[known])
        row = np.full(len(cam), -1, np.int64)
        row[known] = layout.row(cam[known])
        across = side * (P[:, 0] - midline_x(kp, roles, P[:, 1]))   # < 0: past the midline
        for r in (0, 1):
            sel = (row == r) & (side != 0)
            total[r] += int(sel.sum())
            hit = sel & (across < 0)
            past[r].append(np.c_[-across[hit], P[hit, 2]])
    print(f"{len(plys)} scans of {root}")
    for r, name in ((0, "lower rows"), (1, "upper rows")):
        a = np.concatenate(past[r])
        q = np.percentile(a[:, 0] * 100, [25, 50, 75, 90])
        z = np.percentile(a[:, 1], [10, 50, 90])
        print(f"{name}: {100 * len(a) / max(total[r], 1):.2f} % of their points past the midline; "
              f"cm past it: quartiles {q[0]:.1f} / {q[1]:.1f} / {q[2]:.1f}, p90 {q[3]:.1f} "
              f"({100 * np.mean(a[:, 0] < 0.03):.0f} % within 3 cm); z p10 / p50 / p90 "
              f"{z[0]:.2f} / {z[1]:.2f} / {z[2]:.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
