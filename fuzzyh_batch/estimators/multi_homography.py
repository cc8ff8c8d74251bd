"""The ``multi-homography`` estimator: the range matrix whose image rows contain the foot row.

No fuzzy logic: each foot point (u, v) goes to the one range matrix whose rows (the rows of
its near and far end on the track centre line) contain v; where two ranges overlap, the one
whose centre row is nearest v; where none contains v, the range whose rows are nearest.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from fuzzyh_batch.calibration import MatrixSet, NamedMatrix, consecutive_ranges, fit_range
from fuzzyh_batch.errors import CalibrationError
from fuzzyh_batch.estimators.ground import CalibratedParams, cached_calibration, check_calibration, plane_estimates
from fuzzyh_batch.motion.compensate import compensated_feet
from fuzzyh_batch.types import Detections, DistanceEstimates, Frame, Rails


class MultiHomographyParams(CalibratedParams):
    ranges: Literal["calibration", "consecutive"] = Field(
        "calibration",
        description="calibration: the range matrices of the calibration file; consecutive: a matrix "
        "(four-point, exact) for every pair of consecutive rail marks of the calibration",
    )
    matrices: list[str] | None = Field(
        None, description="with ranges: calibration, only these matrix names (default: every range matrix)"
    )

    @field_validator("matrices")
    @classmethod
    def _known(cls, value, info: ValidationInfo):
        cal = check_calibration(info.data.get("calibration"), info)
        unknown = [n for n in value or [] if cal is not None and n not in cal.matrices]
        if unknown:
            raise ValueError(f"no matrix {unknown[0]!r} in {cal.source}; it has: {', '.join(cal.matrices)}")
        return value


class MultiHomographyEstimator:
    def __init__(self, params: MultiHomographyParams):
        cal = cached_calibration(params.calibration)
        self.calibration = cal
        if params.ranges == "consecutive":
            marks = cal.ideal_marks()  # where the matrices see the rails (undistorted)
            found = [fit_range(marks, near, far, "ends", cal.centreline) for near, far in consecutive_ranges(marks)]
        elif params.matrices:
            found = sorted((cal.matrix(n) for n in params.matrices), key=lambda m: m.range_m)
        else:
            found = cal.range_matrices()
        if not found:
            raise CalibrationError(
                f"{params.calibration}: no range matrices; calibrate with --range, or set ranges: consecutive"
            )
        self.matrices: list[NamedMatrix] = found
        self._stack = MatrixSet(found)
        rows = np.array([m.rows for m in found])
        self._top = rows.min(axis=1)  # far end: smaller row
        self._bottom = rows.max(axis=1)
        self._centre = rows.mean(axis=1)
        self.range_m = (min(m.range_m[0] for m in found), max(m.range_m[1] for m in found))
        self.compensate = params.compensate

    def choose(self, v: np.ndarray) -> np.ndarray:
        """Index of the matrix for each foot row v."""
        v = np.asarray(v, dtype=np.float64)[:, None]
        # Containing ranges rank by how near their centre row is; every other range ranks
        # after them, by how far v is from its rows.
        gap = np.maximum(self._top - v, 0) + np.maximum(v - self._bottom, 0)
        key = np.where(gap > 0, 1e9 + gap, np.abs(v - self._centre))
        return np.argmin(key, axis=1)

    def estimate(self, frame: Frame, detections: Detections, rails: Rails | None) -> DistanceEstimates:
        uv = self.calibration.to_ideal(compensated_feet(detections, rails, self.compensate))
        which = self.choose(uv[:, 1]) if len(uv) else np.zeros(0, dtype=int)
        d = self._stack.world(which, uv)[:, 1]
        with np.errstate(invalid="ignore"):
            inside = (d >= self.range_m[0] - 1e-6) & (d <= self.range_m[1] + 1e-6)
        return plane_estimates("multi-homography", d, inside)
