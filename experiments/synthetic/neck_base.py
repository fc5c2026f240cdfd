"""Where the neck keypoint lies as the head moves: generator v4 against v5.

    python experiments/synthetic/neck_base.py [OUT.png]

One default animal (legs straight, no yaw), its neck pitched -40, 0 and +40 degrees, seen
from its right side (the animal frame: y along the body, head toward -y; z up): the
mesh's vertices, the neck keypoint (red) and the fore-leg tops (blue). Top row: v4 (the
neck pivots about a root inside the trunk and its keypoint sits 0.35 m along it); bottom
row: v5 (`animal.neck_base_arc` 0.24: the neck bends at its base and is annotated there).
Prints how far ahead of the fore-leg tops the neck keypoint lies in each.
"""
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from semkp.scan import CATTLE
from semkp.synthetic import load_preset
from semkp.synthetic.body import build_body
from semkp.synthetic.params import sample_animal

PITCHES = (-40.0, 0.0, 40.0)


def main(argv) -> int:
    out = Path(argv[0]) if argv else Path(__file__).with_name("neck_base.png")
    g = load_preset("default")
    p = sample_animal(np.random.default_rng(3), g.animal, g.posture)
    p = p.replace(leg_swing=(0.0,) * 4, neck_yaw=0.0, yaw=0.0)
    neck, fore = CATTLE.names.index("neck"), [CATTLE.names.index(n) for n in ("right_front_leg", "left_front_leg")]
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), sharex=True, sharey=True)
    for row, (arc, name) in enumerate(((0.0, "v4: the keypoint rides up the neck"),
                                       (g.animal.neck_base_arc, "v5: the neck bends at its base"))):
        for col, pitch in enumerate(PITCHES):
            b = build_body(p.replace(neck_pitch=pitch, neck_base_arc=arc))
            v, k = b.mesh.vertices, b.keypoints
            ax = axes[row, col]
            side = v[:, 0] < 0.05
            ax.scatter(v[side, 1], v[side, 2], s=0.3, c="0.6", rasterized=True)
            ax.scatter(k[fore, 1], k[fore, 2], c="tab:blue", s=40, marker="x")
            ax.scatter(k[neck, 1], k[neck, 2], c="tab:red", s=60, marker="x")
            ahead = k[fore, 1].mean() - k[neck, 1]
            ax.set_title(f"{name}\nneck pitch {pitch:+.0f} deg: {100 * ahead:.0f} cm ahead of the fore-leg tops",
                         fontsize=9)
            ax.set_aspect("equal")
            print(f"{name}, pitch {pitch:+.0f}: neck keypoint {100 * ahead:.1f} cm ahead of the fore-leg "
                  f"tops, {100 * (k[neck, 2] - k[fore, 2].mean()):.1f} cm above them")
    for ax in axes[1]:
        ax.set_xlabel("y (m, head toward -y)")
    for ax in axes[:, 0]:
        ax.set_ylabel("z (m)")
    axes[0, 0].set_xlim(-1.2, 1.4)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"written: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
