"""The race around the animal: floor, walls (solid kickboards low, a top rail high),
and the known race box that removes them from a merged cloud (as the real pipeline
removes its background)."""
from __future__ import annotations

import numpy as np
import trimesh

from semkp.synthetic.config import RigConfig


def race_mesh(r: RigConfig) -> trimesh.Trimesh:
    """Floor and both walls of the race (rig frame). The walls sit just outside the
    race width; the kickboards stop below the lower cameras' view of the near flank
    (so they only show through the gap under the belly, on the far side)."""
    xc, w, fz = r.race_center_x, r.race_width, r.floor_z
    y0, y1 = r.center_y - 2.5, r.center_y + 2.5
    parts = [trimesh.creation.box(bounds=[[xc - 2.0, y0, fz - 0.05], [xc + 2.0, y1, fz]])]
    for s in (-1.0, 1.0):
        x = xc + s * (w / 2 + 0.015)
        parts.append(trimesh.creation.box(
            bounds=[[x - 0.015, y0, fz], [x + 0.015, y1, fz + r.kickboard_height]]))
        parts.append(trimesh.creation.box(
            bounds=[[x - 0.03, y0, r.rail_z - 0.04], [x + 0.03, y1, r.rail_z + 0.04]]))
    return trimesh.util.concatenate(parts)


def race_box_mask(points: np.ndarray, r: RigConfig) -> np.ndarray:
    """(n,) bool: inside the race box (between the walls less a margin, above the floor
    plus a margin, between the gates). points (n,3) rig frame, metres."""
    half = r.race_width / 2 - r.box_margin
    return ((np.abs(points[:, 0] - r.race_center_x) < half)
            & (points[:, 2] > r.floor_z + r.floor_margin)
            & (points[:, 1] > r.box_y[0]) & (points[:, 1] < r.box_y[1]))
