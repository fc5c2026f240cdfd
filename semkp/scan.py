"""The Scan record and the keypoint schema.

A scan is one merged multi-camera point cloud of one animal with its annotated
keypoints. Everything downstream (geodesics, augmentation, batching) reads and writes
this record, so its fields and shapes are the contract between stages:

    points          (n, 3) float32, metres, rig frame (x lateral, y along, z up)
    camera          (n,)   int64, id of the camera that saw each point (0 if unknown)
    keypoint_index  (m,)   int64, the vertex index of each keypoint; -1 where the
                           keypoint's point is not in this cloud (its camera was dropped)
    keypoints       (m, 3) float32, keypoint coordinates, metres
    geodesic        (n, m) float64 or None, geodesic distance point -> keypoint, metres
    normals         (n, 3) float32 or None
    curvature       (n,)   float32 or None
    name            str

The keypoint schema (names, flip permutation) comes from config
(`conf/keypoints/*.yaml`), so another animal is a new yaml, not new code.
"""
from __future__ import annotations

from pathlib import Path

import dataclasses
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from semkp.errors import SemkpError


@dataclass(frozen=True)
class KeypointSchema:
    """Ordered keypoint names and the column permutation that mirroring x implies.

    `flip_permutation[j]` is the keypoint that keypoint `j` becomes when the cloud is
    mirrored in x (left and right swap). It must be an involution, must fix every
    midline keypoint, and must send each `left*` name to its `right*` twin.
    """

    names: tuple[str, ...]
    flip_permutation: tuple[int, ...]
    left_token: str = "left"
    right_token: str = "right"

    def __post_init__(self):
        names, perm = tuple(self.names), tuple(int(p) for p in self.flip_permutation)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "flip_permutation", perm)
        m = len(names)
        if m == 0:
            raise SemkpError("keypoint schema: no keypoint names")
        if len(set(names)) != m:
            raise SemkpError(f"keypoint schema: duplicate names in {list(names)}")
        if len(perm) != m:
            raise SemkpError(
                f"keypoint schema: flip_permutation has {len(perm)} entries for {m} names")
        if sorted(perm) != list(range(m)):
            raise SemkpError(f"keypoint schema: flip_permutation {list(perm)} is not a "
                             f"permutation of 0..{m - 1}")
        for j, p in enumerate(perm):
            if perm[p] != j:
                raise SemkpError(f"keypoint schema: flip_permutation {list(perm)} is not an "
                                 f"involution ({j} -> {p} -> {perm[p]})")
            twin = self.mirror_name(names[j])
            if names[p] != twin:
                raise SemkpError(f"keypoint schema: flip sends '{names[j]}' to '{names[p]}', "
                                 f"expected '{twin}'")

    def mirror_name(self, name: str) -> str:
        """The name a keypoint gets in the mirrored animal (`left` <-> `right`)."""
        lt, rt, tmp = self.left_token, self.right_token, "\x00"
        return name.replace(lt, tmp).replace(rt, lt).replace(tmp, rt)

    @property
    def m(self) -> int:
        return len(self.names)

    @classmethod
    def from_config(cls, cfg: Mapping) -> "KeypointSchema":
        """Build from a mapping with `names` and `flip_permutation` (a Hydra node)."""
        try:
            return cls(names=tuple(cfg["names"]),
                       flip_permutation=tuple(cfg["flip_permutation"]),
                       left_token=cfg.get("left_token", "left"),
                       right_token=cfg.get("right_token", "right"))
        except KeyError as e:
            raise SemkpError(f"keypoint schema: missing key {e}") from None


def schema_of_config(name: str) -> KeypointSchema:
    """The keypoint schema of conf/keypoints/<name>.yaml (the one place a schema is written)."""
    import yaml
    from semkp.cli import CONF_DIR
    path = Path(CONF_DIR) / "keypoints" / f"{name}.yaml"
    if not path.is_file():
        raise SemkpError("no such keypoint schema", path)
    return KeypointSchema.from_config(yaml.safe_load(path.read_text()))


#: The cattle schema of the paper: conf/keypoints/cattle.yaml, read once.
CATTLE = schema_of_config("cattle")


@dataclass
class Scan:
    """One merged scan; see the module docstring for shapes and units."""

    points: np.ndarray
    keypoint_index: np.ndarray
    keypoints: np.ndarray
    camera: np.ndarray | None = None
    geodesic: np.ndarray | None = None
    normals: np.ndarray | None = None
    curvature: np.ndarray | None = None
    name: str = "scan"

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=np.float32)
        if self.points.ndim != 2 or self.points.shape[1] != 3:
            raise SemkpError(f"scan '{self.name}': points must be (n, 3), got {self.points.shape}")
        n = self.points.shape[0]
        # Missing camera ids mean one camera (id 0).
        self.camera = (np.zeros(n, np.int64) if self.camera is None
                       else np.asarray(self.camera).astype(np.int64).reshape(-1))
        self.keypoint_index = np.asarray(self.keypoint_index).astype(np.int64).reshape(-1)
        self.keypoints = np.asarray(self.keypoints, dtype=np.float32).reshape(-1, 3)
        if self.geodesic is not None:
            self.geodesic = np.asarray(self.geodesic, dtype=np.float64)
        if self.normals is not None:
            self.normals = np.asarray(self.normals, dtype=np.float32)
        if self.curvature is not None:
            self.curvature = np.asarray(self.curvature, dtype=np.float32).reshape(-1)
        self.validate()

    @property
    def n(self) -> int:
        return self.points.shape[0]

    @property
    def m(self) -> int:
        return self.keypoint_index.shape[0]

    def validate(self) -> None:
        """Raise SemkpError if the arrays disagree in length or hold bad values."""
        n, m, who = self.n, self.m, f"scan '{self.name}'"
        if self.camera.shape != (n,):
            raise SemkpError(f"{who}: camera has {self.camera.shape[0]} entries for {n} points")
        if self.keypoints.shape != (m, 3):
            raise SemkpError(f"{who}: {self.keypoints.shape[0]} keypoints for {m} keypoint indices")
        if m and (self.keypoint_index.min() < -1 or self.keypoint_index.max() >= n):
            raise SemkpError(f"{who}: keypoint index out of range 0..{n - 1}")
        if self.geodesic is not None and self.geodesic.shape != (n, m):
            raise SemkpError(f"{who}: geodesic is {self.geodesic.shape}, expected {(n, m)}")
        if self.normals is not None and self.normals.shape != (n, 3):
            raise SemkpError(f"{who}: normals are {self.normals.shape}, expected {(n, 3)}")
        if self.curvature is not None and self.curvature.shape != (n,):
            raise SemkpError(f"{who}: curvature has {self.curvature.shape[0]} entries for {n} points")
        if not np.isfinite(self.points).all():
            raise SemkpError(f"{who}: points contain NaN or inf")

    def replace(self, **changes) -> "Scan":
        """A copy with some fields replaced (arrays are not copied)."""
        return dataclasses.replace(self, **changes)

    def select(self, rows: np.ndarray) -> "Scan":
        """Keep the given point rows (index array or boolean mask). Keypoint indices are
        remapped; a keypoint whose point is not kept gets index -1 (its coordinates and
        its target column stay: the heat map is still defined on the kept points)."""
        rows = np.asarray(rows)
        if rows.dtype == bool:
            rows = np.flatnonzero(rows)
        new_index = np.full(self.n + 1, -1, np.int64)  # slot n maps index -1 to -1
        new_index[rows] = np.arange(rows.size)
        kpi = new_index[self.keypoint_index]
        take = lambda a: None if a is None else a[rows]
        return dataclasses.replace(self, points=self.points[rows], camera=self.camera[rows],
                                   keypoint_index=kpi, geodesic=take(self.geodesic),
                                   normals=take(self.normals), curvature=take(self.curvature))
