"""Where the track is and how large things are along it, for the detectors.

Both the rail marks file and the calibration file carry ``image_size``, ``gauge_m`` and
``marks``; either gives the rails at known distances. On a plane the gauge in pixels grows
linearly with the image row (both go as 1/distance), so a person of height ``h`` metres whose
feet are at row ``v`` is about ``h * gauge_px(v) / gauge_m`` pixels tall.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import AfterValidator

from fuzzyh_batch.calibration.marks import RailMarks, load_track_marks
from fuzzyh_batch.errors import CalibrationError
from fuzzyh_batch.params import InputPath
from fuzzyh_batch.types import Rails


def _readable_marks(path: Path) -> Path:
    if path.exists():  # (existence is InputPath's check, skipped when files are not checked)
        try:
            load_track_marks(path)
        except CalibrationError as exc:
            raise ValueError(str(exc)) from None
    return path


MarksFile = Annotated[InputPath, AfterValidator(_readable_marks)]
"""A parameter naming a rail marks or calibration file, checked when the pipeline is validated."""


def rails_from_marks(marks: RailMarks) -> Rails:
    """The rails as the straight polylines through the marks."""
    return Rails(
        left=[m.left for m in marks.marks],
        right=[m.right for m in marks.marks],
        gauge_m=marks.gauge_m,
    )


class TrackProfile:
    """Rail positions as a function of image row, known along the rails and extended beyond
    both ends along straight lines fitted to the end points (the track continues straight
    where the rails were not seen)."""

    def __init__(self, rails: Rails):
        self.rails = rails
        self.gauge_m = rails.gauge_m
        self._left_fit = _end_fits(rails.left)
        self._right_fit = _end_fits(rails.right)

    @classmethod
    def from_marks(cls, marks: RailMarks) -> "TrackProfile":
        return cls(rails_from_marks(marks))

    def u_at(self, v) -> tuple[np.ndarray, np.ndarray]:
        """u of the left and right rail at row(s) v, extrapolated beyond the known rows."""
        v = np.asarray(v, dtype=np.float64)
        return _extended(self.rails.left, self._left_fit, v), _extended(self.rails.right, self._right_fit, v)

    def gauge_px(self, v) -> np.ndarray:
        """Distance between the rails at row(s) v, pixels; 0 at and above the horizon."""
        ul, ur = self.u_at(v)
        return np.maximum(ur - ul, 0.0)

    def height_px(self, v, height_m: float) -> np.ndarray:
        """Image height, pixels, of an object ``height_m`` tall standing at row(s) v."""
        return self.gauge_px(v) * (height_m / self.gauge_m)


def _end_fits(polyline: np.ndarray) -> tuple[tuple[float, float], tuple[float, float]]:
    """(slope, intercept) of u over v through the top and through the bottom end points."""
    k = max(2, len(polyline) // 4)
    return _line(polyline[:k]), _line(polyline[-k:])


def _line(points: np.ndarray) -> tuple[float, float]:
    v, u = points[:, 1], points[:, 0]
    if np.ptp(v) <= 0:
        return 0.0, float(u.mean())
    slope, intercept = np.polyfit(v, u, 1)
    return float(slope), float(intercept)


def _extended(polyline: np.ndarray, fits, v: np.ndarray) -> np.ndarray:
    (ts, ti), (bs, bi) = fits
    vs = polyline[:, 1]
    out = np.interp(v, vs, polyline[:, 0])
    out = np.where(v < vs[0], ts * v + ti, out)
    return np.where(v > vs[-1], bs * v + bi, out)
