"""The ``pinhole-height`` estimator: distance from the height of the box.

A pinhole camera sees an object of height H metres at depth Z as h = fy * H / Z pixels, so
Z = fy * H / h. H comes from the object's label (a person 1.75 m by default); fy from the
parameter ``focal_px`` or, without it, from the calibration: its camera model's fy where it has
one (``calibrate-camera``), else its rail marks (see
:meth:`fuzzyh_batch.calibration.Calibration.focal_px`: square pixels, so fy = fx, measured
on the rail gauge). With a camera model whose lens distorts, the box height is measured
between its top and bottom centre points undistorted. This method does not use the track plane, so it has no horizon and no
calibrated range: boxes of unknown label give NaN with reason ``unsupported``.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field, model_validator

from fuzzyh_batch.errors import CalibrationError
from fuzzyh_batch.estimators.ground import CalibrationFile, cached_calibration
from fuzzyh_batch.params import StageParams
from fuzzyh_batch.types import REASON_INVALID, REASON_UNSUPPORTED, Detections, DistanceEstimates, Frame, Rails


class PinholeHeightParams(StageParams):
    calibration: CalibrationFile | None = Field(
        None, description="calibration file; its rail marks give fy when focal_px is not set"
    )
    focal_px: float | None = Field(None, gt=0, description="vertical focal length fy, pixels (default: from the calibration)")
    heights_m: dict[str, float] = Field(
        default_factory=lambda: {"person": 1.75}, description="real height of each object class, metres"
    )
    default_height_m: float | None = Field(
        None, gt=0, description="height for labels not in heights_m, metres (default: none, those get NaN)"
    )

    @model_validator(mode="after")
    def _need_focal(self):
        if self.focal_px is None and self.calibration is None:
            raise ValueError("set focal_px or calibration (to derive fy from its rail marks)")
        if any(not (h > 0) for h in self.heights_m.values()):
            raise ValueError("heights_m: every height must be a positive number of metres")
        return self


class PinholeHeightEstimator:
    def __init__(self, params: PinholeHeightParams):
        cal = cached_calibration(params.calibration) if params.calibration is not None else None
        self._undistort = cal if cal is not None and cal.corrects_distortion else None
        if params.focal_px is not None:
            self.focal_px = params.focal_px
        else:
            try:
                self.focal_px = cal.focal_px()
            except CalibrationError as exc:
                raise CalibrationError(f"{cal.source}: {exc}") from None
        self.heights_m = dict(params.heights_m)
        self.default_height_m = params.default_height_m

    def estimate(self, frame: Frame, detections: Detections, rails: Rails | None) -> DistanceEstimates:
        fallback = np.nan if self.default_height_m is None else self.default_height_m
        # One look-up per distinct label, not per detection.
        labels, which = np.unique(detections.label.astype(str), return_inverse=True)
        real = np.array([self.heights_m.get(label, fallback) for label in labels], dtype=np.float64)[which.reshape(-1)]
        px = detections.heights
        if self._undistort is not None and len(detections):
            xyxy = detections.xyxy
            centre = (xyxy[:, 0] + xyxy[:, 2]) * 0.5
            ends = self._undistort.to_ideal(np.concatenate([np.c_[centre, xyxy[:, 1]], np.c_[centre, xyxy[:, 3]]]))
            px = ends[len(xyxy):, 1] - ends[: len(xyxy), 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(px > 0, self.focal_px * real / px, np.nan)
        reasons = np.full(len(d), None, dtype=object)
        reasons[~(px > 0)] = REASON_INVALID
        reasons[np.isnan(real)] = REASON_UNSUPPORTED
        return DistanceEstimates("pinhole-height", d, reasons).sanitised()
