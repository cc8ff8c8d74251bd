"""What the calibrated estimators share: the calibration parameter and the reasons rule.

Every estimator that stands on the track plane follows one rule so that no wrong number reaches
a writer: a foot point at or above the horizon, or behind the camera, gives NaN with reason
``above_horizon``; a distance outside the calibrated range is given with reason
``extrapolated``; anything negative or non-finite left over becomes NaN (``invalid``). Each
corrects its foot points for the frame's pitch offset (``compensate: rails``, see
fuzzyh_batch.motion) when the frame's rails carry one.

The calibration file is read when the pipeline is validated (so ``fuzzyh-batch validate``
reports a broken one, or an unknown matrix name, before any frame is read) and cached by path
and modification time, so the fresh stages the runner builds per recording do not re-read it.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import AfterValidator, Field, ValidationInfo

from fuzzyh_batch.calibration import Calibration, load_calibration
from fuzzyh_batch.errors import CalibrationError
from fuzzyh_batch.motion.compensate import Compensated
from fuzzyh_batch.params import InputPath, StageParams
from fuzzyh_batch.types import REASON_ABOVE_HORIZON, REASON_EXTRAPOLATED, DistanceEstimates


def cached_calibration(path: str | Path) -> Calibration:
    """:func:`load_calibration`, re-read only when the file changed."""
    path = Path(path)
    try:
        stat = path.stat()
    except OSError:
        return load_calibration(path)  # raises the one-line error
    return _load(str(path), stat.st_mtime_ns, stat.st_size)


@lru_cache(maxsize=16)
def _load(path: str, mtime_ns: int, size: int) -> Calibration:
    return load_calibration(path)


def check_calibration(path: Path | None, info: ValidationInfo) -> Calibration | None:
    """Load the calibration while validating parameters (unless files are not checked);
    a problem becomes a validation error on the key."""
    if path is None or (info.context or {}).get("check_files", True) is False:
        return None
    try:
        return cached_calibration(path)
    except CalibrationError as exc:
        raise ValueError(str(exc)) from None


def _readable_calibration(path: Path, info: ValidationInfo) -> Path:
    check_calibration(path, info)
    return path


CalibrationFile = Annotated[InputPath, AfterValidator(_readable_calibration)]
"""A calibration file parameter, read (and so checked) when the pipeline is validated."""


def known_matrix(value: str | None, info: ValidationInfo) -> str | None:
    """Validator of a ``matrix`` parameter: a matrix name the stage's ``calibration`` has
    (checked when the calibration is read at validation)."""
    cal = check_calibration(info.data.get("calibration"), info)
    if cal is not None and value is not None and value not in cal.matrices:
        raise ValueError(f"no matrix {value!r} in {cal.source}; it has: {', '.join(cal.matrices)}")
    return value


class _CalibrationFileParams(StageParams):
    calibration: CalibrationFile = Field(
        description="calibration file written by `fuzzyh-batch calibrate` (YAML), relative to the pipeline file"
    )


class CalibratedParams(Compensated, _CalibrationFileParams):
    """Parameters of an estimator that needs a calibration file (and stands on its track
    plane, so corrects its foot points for the camera's pitch: ``compensate``)."""


def plane_estimates(name: str, metres: np.ndarray, inside: np.ndarray) -> DistanceEstimates:
    """Estimates of a track-plane method: NaN -> ``above_horizon``, outside the calibrated
    range (``inside`` False) -> ``extrapolated``, then sanitised."""
    metres = np.asarray(metres, dtype=np.float64)
    reasons = np.full(len(metres), None, dtype=object)
    reasons[~np.asarray(inside, dtype=bool)] = REASON_EXTRAPOLATED
    reasons[np.isnan(metres)] = REASON_ABOVE_HORIZON
    return DistanceEstimates(name, metres, reasons).sanitised()
