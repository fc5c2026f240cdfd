"""The camera layout of a rig: which camera id sits on which side and in which row.

Read from `conf/cameras/*.yaml` (default `rig17`, the real rig's ids): the generator
numbers its simulated cameras with it, the test-time faults use it to drop a whole row,
and the realism statistics use it to tell side cameras from the top one.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from semkp.errors import SemkpError

#: The rows of a layout, in a fixed order: side (-1 right, +1 left, 0 top) and row
#: (0 lower, 1 upper, 2 top) of each.
ROWS = {"right_lower": (-1, 0), "right_upper": (-1, 1), "left_lower": (1, 0),
        "left_upper": (1, 1), "top": (0, 2)}


@dataclass(frozen=True)
class CameraLayout:
    """rows: row name -> camera ids, front of the race (low y) to the rear."""
    rows: Mapping[str, tuple]

    @classmethod
    def from_config(cls, cfg: Any) -> "CameraLayout":
        """A layout from a mapping (a Hydra node or dict); SemkpError on a missing or
        unknown row, a repeated id or a negative one."""
        try:
            from omegaconf import DictConfig, OmegaConf
            if isinstance(cfg, DictConfig):
                cfg = OmegaConf.to_container(cfg, resolve=True)
        except ImportError:  # pragma: no cover - omegaconf is a dependency
            pass
        if isinstance(cfg, CameraLayout):
            return cfg
        if not isinstance(cfg, Mapping):
            raise SemkpError(f"camera layout: expected a mapping of rows, got {cfg!r}")
        unknown = sorted(set(cfg) - set(ROWS))
        if unknown:
            raise SemkpError(f"camera layout: unknown row '{unknown[0]}' "
                             f"(rows: {', '.join(ROWS)})")
        missing = [r for r in ROWS if r not in cfg]
        if missing:
            raise SemkpError(f"camera layout: missing row '{missing[0]}'")
        rows = {}
        for name in ROWS:
            ids = cfg[name]
            if not isinstance(ids, (list, tuple)) or not all(
                    isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in ids):
                raise SemkpError(f"camera layout: {name} must be a list of camera ids "
                                 f"(non-negative integers), got {ids!r}")
            rows[name] = tuple(int(i) for i in ids)
        flat = [i for ids in rows.values() for i in ids]
        if len(set(flat)) != len(flat):
            dup = next(i for i in flat if flat.count(i) > 1)
            raise SemkpError(f"camera layout: camera id {dup} is listed twice")
        return cls(rows)

    @classmethod
    def default(cls) -> "CameraLayout":
        """The real rig's layout, read from conf/cameras/rig17.yaml."""
        from pathlib import Path

        from omegaconf import OmegaConf
        path = Path(__file__).resolve().parent.parent / "conf" / "cameras" / "rig17.yaml"
        return cls.from_config(OmegaConf.load(path))

    @property
    def ids(self) -> np.ndarray:
        """Every camera id, sorted, (k,) int64."""
        return np.array(sorted(i for ids in self.rows.values() for i in ids), np.int64)

    @property
    def n_cameras(self) -> int:
        return sum(len(v) for v in self.rows.values())

    def _table(self, which: int) -> dict:
        return {i: ROWS[name][which] for name, ids in self.rows.items() for i in ids}

    def side(self, ids) -> np.ndarray:
        """Side of each camera id: -1 right (-x), +1 left (+x), 0 top; (k,) int64.
        SemkpError on an id the layout does not know."""
        return self._lookup(ids, 0)

    def row(self, ids) -> np.ndarray:
        """Row of each camera id: 0 lower, 1 upper, 2 top; (k,) int64."""
        return self._lookup(ids, 1)

    def _lookup(self, ids, which: int) -> np.ndarray:
        table = self._table(which)
        ids = np.asarray(ids, np.int64).reshape(-1)
        bad = [int(i) for i in np.unique(ids) if int(i) not in table]
        if bad:
            raise SemkpError(f"camera layout: camera id {bad[0]} is not in the layout "
                             f"(ids {self.ids.min()}..{self.ids.max()})")
        return np.array([table[int(i)] for i in ids], np.int64)

    @property
    def side_cameras(self) -> np.ndarray:
        """Ids of the side cameras (both sides, both rows), sorted."""
        return np.array(sorted(i for n, v in self.rows.items() if n != "top" for i in v),
                        np.int64)
