"""The ``homography`` estimator: one named matrix of the calibration, H^-1 applied to the foot point."""

from __future__ import annotations

from pydantic import Field, field_validator

from fuzzyh_batch.estimators.ground import CalibratedParams, cached_calibration, known_matrix, plane_estimates
from fuzzyh_batch.motion.compensate import compensated_feet
from fuzzyh_batch.types import Detections, DistanceEstimates, Frame, Rails


class HomographyParams(CalibratedParams):
    matrix: str | None = Field(
        None, description="name of the calibration matrix to use, e.g. H400-600 (default: the full-range one)"
    )

    _known = field_validator("matrix")(known_matrix)


class HomographyEstimator:
    """Distance = y of H^-1 (u, v, 1) for the foot point (u, v) of each box."""

    def __init__(self, params: HomographyParams):
        self.calibration = cached_calibration(params.calibration)
        self.matrix = self.calibration.matrix(params.matrix)
        self.compensate = params.compensate

    def estimate(self, frame: Frame, detections: Detections, rails: Rails | None) -> DistanceEstimates:
        feet = compensated_feet(detections, rails, self.compensate)
        d = self.matrix.distance(self.calibration.to_ideal(feet))
        return plane_estimates("homography", d, self.matrix.in_range(d))
