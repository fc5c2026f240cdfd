"""The shape decoder's knobs (semkp.shape.decode): what training chooses on the validation
split and stores in the checkpoint's meta, what a command may override, and the checks
that refuse a value the decoder cannot use, in one line.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from semkp.errors import SemkpError
from semkp.shape.cameras import MISSING_ALONE, MISSING_FREE, MISSING_WEIGHT, check_shares, read_missing
from semkp.shape.heat_fit import HOLE_SUPPORT, check_peak, check_share, check_support


@dataclass
class DecoderSettings:
    """The decoder's knobs. `weight` and `missing_heat` are chosen on the validation
    split by training (semkp.shape.fit.choose_settings) and stored in the checkpoint."""

    weight: float = 1.0            # of the shape term d2 / 2 against -log heat
    missing_heat: float = 0.05     # the heat a placed keypoint is charged as
    n_candidates: int = 6          # heat modes per keypoint
    nms_radius: float = 0.08       # metres between two modes of one keypoint
    min_relative_heat: float = 0.1 # a mode below this share of the peak is not a candidate
    top_points: int = 512          # hottest points per keypoint searched for modes
    radius: float = 0.03           # metres: the sub-point refinement (as `refined`)
    shape_refine: float = 0.0      # m^2: the searched keypoints' error variance in the
                                   # joint MAP refinement (0: none; ShapeModel.map_refine)
    heat_fit: float = 0.0          # m: radius of the heat fit of each searched keypoint
                                   # (0: none; semkp.shape.heat_fit), before the
                                   # joint refinement
    heat_fit_peak: str = "local"   # the heat fit reads heats against the hottest point
                                   # near the start ("local"), with the peak free ("free"),
                                   # free only where a keypoint lost its support ("hole"),
                                   # or both fits blended ("blend", by heat_fit_share)
    support_ref: list | None = None  # peak "hole": each keypoint's reference count of points
                                     # within heat_fit.SUPPORT_RADIUS (the median over the
                                     # clean validation scans; semkp.shape.fit)
    hole_support: float = HOLE_SUPPORT  # peak "hole": a keypoint is in a hole below this
                                        # share of its reference (over the scan's median)
    heat_fit_share: float = 0.0    # peak "blend": the free-peak fit's share of each keypoint,
                                   # (1 - share) x_local + share x_free (semkp.shape.fit
                                   # chooses it on the clean validation scans)
    camera_ids: list | None = None   # the rig's cameras (ids seen in the clean validation
                                     # scans; None: no camera reading, semkp.shape.cameras)
    camera_share: list | None = None # (m, C): each keypoint's mean share of its points
                                     # within 10 cm per camera of camera_ids
    missing_cameras: bool = True     # read the missing cameras where the table is stored
                                     # (the thirty-third pre-registered test adopted it;
                                     # a command's missing_cameras=false turns it off)
    missing_free: float = MISSING_FREE    # a keypoint losing this share: free-peak heat fit
    missing_alone: float = MISSING_ALONE  # ... this share: left to the shape model, its
    missing_weight: float = MISSING_WEIGHT  # observation weighted so in the refinement
    missing_hit_weight: float = 1.0  # a keypoint losing missing_free (not missing_alone):
                                     # its observation's weight in the refinement (< 1 where
                                     # tau was chosen after the fit and it keeps the first
                                     # tau's variance: semkp.shape.fit, refine_hit_first)

    def check(self) -> "DecoderSettings":
        if not self.weight >= 0:
            raise SemkpError(f"shape decoder: weight = {self.weight}, expected >= 0")
        if not 0 < self.missing_heat <= 1:
            raise SemkpError(f"shape decoder: missing_heat = {self.missing_heat}, expected in (0, 1]")
        if int(self.n_candidates) < 1 or int(self.top_points) < 1:
            raise SemkpError("shape decoder: n_candidates and top_points must be >= 1")
        if not self.radius > 0 or not self.nms_radius > 0:
            raise SemkpError("shape decoder: radius and nms_radius must be positive metres")
        if not self.shape_refine >= 0:
            raise SemkpError(f"shape decoder: shape_refine = {self.shape_refine}, expected >= 0 (m^2)")
        if not self.heat_fit >= 0:
            raise SemkpError(f"shape decoder: heat_fit = {self.heat_fit}, expected >= 0 metres (0: off)")
        check_peak(self.heat_fit_peak, "shape decoder: heat_fit_peak")
        if self.heat_fit_peak == "hole" and self.heat_fit > 0:
            check_support(self.support_ref, self.hole_support, who="shape decoder")
        check_share(self.heat_fit_share, who="shape decoder")
        check_shares(self.camera_ids, self.camera_share)
        if not (0 < self.missing_free <= 1 and 0 < self.missing_alone <= 1 and 0 < self.missing_weight <= 1
                and 0 < self.missing_hit_weight <= 1):
            raise SemkpError(f"shape decoder: missing_free = {self.missing_free}, missing_alone = "
                             f"{self.missing_alone}, missing_weight = {self.missing_weight}, missing_hit_weight = "
                             f"{self.missing_hit_weight}, expected each in (0, 1]")
        return self

    def read_cameras(self, camera) -> tuple[list | None, np.ndarray | None]:
        """A scan's camera ids (n,) -> (the rig's cameras with no point in it, [] for none;
        each keypoint's expected loss (m,) from them, None when none is missing)
        (semkp.shape.cameras.read_missing); (None, None) where the reading is off or
        cannot be read (no table, no ids)."""
        if not self.missing_cameras or self.camera_ids is None:
            return None, None
        return read_missing(self.camera_ids, self.camera_share, camera)

    def refine_weights(self, loss) -> np.ndarray | None:
        """Each keypoint's observation weight in the joint refinement, from its expected
        loss (m,) of the missing-camera reading (read_cameras): `missing_weight` where it
        lost at least `missing_alone` (left to the shape model), `missing_hit_weight` where
        at least `missing_free` (hit), else 1. None (nothing missing): None, every weight 1."""
        if loss is None:
            return None
        loss = np.asarray(loss, np.float64)
        return np.where(loss >= float(self.missing_alone), float(self.missing_weight),
                        np.where(loss >= float(self.missing_free), float(self.missing_hit_weight), 1.0))

    def to_meta(self) -> dict:
        return asdict(self)

    @classmethod
    def from_meta(cls, meta: dict) -> "DecoderSettings":
        known = {k: meta[k] for k in cls.__dataclass_fields__ if k in meta}
        return cls(**known).check()
