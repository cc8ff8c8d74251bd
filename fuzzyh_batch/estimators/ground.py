"""What the calibrated estimators share: the calibration parameter and the reasons rule.

Every estimator that stands on the track plane follows one rule so that no wrong number reaches
a writer: a foot point at or above the horizon, or behind the camera, gives NaN with reason
``above_horizon``; a distance outside the calibrated range is given with reason
``extrapolated``; anything negative or non-finite left over becomes NaN (``invalid``).
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from fuzzyh_batch.params import InputPath, StageParams
from fuzzyh_batch.types import REASON_ABOVE_HORIZON, REASON_EXTRAPOLATED, DistanceEstimates


class CalibratedParams(StageParams):
    """Parameters of an estimator that needs a calibration file."""

    calibration: InputPath = Field(
        description="calibration file written by `fuzzyh-batch calibrate` (YAML), relative to the pipeline file"
    )


def plane_estimates(name: str, metres: np.ndarray, inside: np.ndarray) -> DistanceEstimates:
    """Estimates of a track-plane method: NaN -> ``above_horizon``, outside the calibrated
    range (``inside`` False) -> ``extrapolated``, then sanitised."""
    metres = np.asarray(metres, dtype=np.float64)
    reasons = np.full(len(metres), None, dtype=object)
    reasons[~np.asarray(inside, dtype=bool)] = REASON_EXTRAPOLATED
    reasons[np.isnan(metres)] = REASON_ABOVE_HORIZON
    return DistanceEstimates(name, metres, reasons).sanitised()
