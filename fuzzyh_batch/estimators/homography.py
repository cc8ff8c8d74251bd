"""The ``homography`` estimator: one named matrix of the calibration, H^-1 applied to the foot point."""

from __future__ import annotations

from pydantic import Field, ValidationInfo, field_validator

from fuzzyh_batch.estimators.ground import CalibratedParams, cached_calibration, check_calibration, plane_estimates
from fuzzyh_batch.types import Detections, DistanceEstimates, Frame, Rails


class HomographyParams(CalibratedParams):
    matrix: str | None = Field(
        None, description="name of the calibration matrix to use, e.g. H400-600 (default: the full-range one)"
    )

    @field_validator("matrix")
    @classmethod
    def _known(cls, value, info: ValidationInfo):
        cal = check_calibration(info.data.get("calibration"), info)
        if cal is not None and value is not None and value not in cal.matrices:
            raise ValueError(f"no matrix {value!r} in {cal.source}; it has: {', '.join(cal.matrices)}")
        return value


class HomographyEstimator:
    """Distance = y of H^-1 (u, v, 1) for the foot point (u, v) of each box."""

    def __init__(self, params: HomographyParams):
        self.calibration = cached_calibration(params.calibration)
        self.matrix = self.calibration.matrix(params.matrix)

    def estimate(self, frame: Frame, detections: Detections, rails: Rails | None) -> DistanceEstimates:
        d = self.matrix.distance(self.calibration.to_ideal(detections.foot_points))
        return plane_estimates("homography", d, self.matrix.in_range(d))
