"""Calibration: rail marks in, named homography matrices out.

>>> from fuzzyh_batch.calibration import load_calibration
>>> cal = load_calibration("calibration.yaml")
>>> cal.matrices["H400-600"].distance(foot_points)   # metres, NaN above the horizon
"""

from fuzzyh_batch.calibration.calibration import (
    PAPER_FULL_RANGE,
    PAPER_RANGES,
    Calibration,
    MatrixSet,
    NamedMatrix,
    calibrate,
    consecutive_ranges,
    fit_range,
    load_calibration,
    matrix_name,
)
from fuzzyh_batch.calibration.marks import RailMark, RailMarks, load_marks

__all__ = [
    "PAPER_FULL_RANGE",
    "PAPER_RANGES",
    "Calibration",
    "MatrixSet",
    "NamedMatrix",
    "RailMark",
    "RailMarks",
    "calibrate",
    "consecutive_ranges",
    "fit_range",
    "load_calibration",
    "load_marks",
    "matrix_name",
]
