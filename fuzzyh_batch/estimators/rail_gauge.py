"""The ``rail-gauge`` estimator: distance from the gauge in pixels between the rails at the foot row.

The rails are gauge_m apart, so at depth Z they are g = f * gauge_m / Z pixels apart. Distance
along the track is then d = a / g + b: with ``focal_px`` set, a = focal_px * gauge_m and b = 0;
otherwise a and b are fitted (least squares) to the calibration's rail marks, which also takes
up the camera's pitch and height (on a flat straight track d is exactly a / g + b).

The gauge at the foot row comes from the frame's rails when the rail finder found them at that
row (rows it only extrapolated do not count: their gauge is the finder's model, not a
measurement), else from the calibration's marks: g is linear in the image row on a flat track, so it is
interpolated linearly between the marks (and extrapolated from the two end marks beyond them),
at the foot row corrected for the frame's pitch (``compensate``; the frame's own rails moved
with the picture and need no correction).
A gauge of zero or less is at or above the vanishing point: NaN, ``above_horizon``. Distances
outside the marked distances are ``extrapolated``; with neither rails at that row nor a
calibration, NaN with ``no_rails``. How often each happened goes to the run's manifest
(``counts()``).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field, model_validator

from fuzzyh_batch.calibration import RailMarks
from fuzzyh_batch.errors import CalibrationError
from fuzzyh_batch.estimators.ground import CalibrationFile, cached_calibration
from fuzzyh_batch.motion.compensate import Compensated, frame_offset
from fuzzyh_batch.types import (
    REASON_ABOVE_HORIZON,
    REASON_EXTRAPOLATED,
    REASON_NO_RAILS,
    Detections,
    DistanceEstimates,
    Frame,
    Rails,
)


class RailGaugeParams(Compensated):
    calibration: CalibrationFile | None = Field(
        None, description="calibration file: its rail marks give the gauge-to-distance law and the gauge where the frame has no rails"
    )
    focal_px: float | None = Field(None, gt=0, description="focal length, pixels: d = focal_px * gauge_m / gauge_px (default: fitted to the marks)")
    gauge_m: float | None = Field(None, gt=0, description="distance between the rails, metres (default: the calibration's, else 1.435)")
    use_frame_rails: bool = Field(True, description="measure the gauge on the frame's rails where they are found")

    @model_validator(mode="after")
    def _need_law(self):
        if self.focal_px is None and self.calibration is None:
            raise ValueError("set focal_px or calibration (to fit the gauge-to-distance law to its rail marks)")
        return self


class MarkGauge:
    """Gauge in pixels as a function of the image row, from rail marks (linear between marks)."""

    def __init__(self, marks: RailMarks):
        rows = np.array([(k.left[1] + k.right[1]) / 2 for k in marks.marks])
        gauges = np.array([math.dist(k.left, k.right) for k in marks.marks])
        order = np.argsort(rows)
        self.rows, self.gauges = rows[order], gauges[order]
        self.distances = marks.distances[order]

    def __call__(self, v) -> np.ndarray:
        v = np.asarray(v, dtype=np.float64)
        g = np.interp(v, self.rows, self.gauges)
        # Beyond the end marks: the straight line through the two outermost marks at that end.
        r, k = self.rows, self.gauges
        low = k[0] + (v - r[0]) * (k[1] - k[0]) / (r[1] - r[0])
        high = k[-1] + (v - r[-1]) * (k[-1] - k[-2]) / (r[-1] - r[-2])
        return np.where(v < r[0], low, np.where(v > r[-1], high, g))


class RailGaugeEstimator:
    def __init__(self, params: RailGaugeParams):
        cal = cached_calibration(params.calibration) if params.calibration is not None else None
        marked = cal is not None and len(cal.marks.marks) >= 2
        if cal is not None and not marked and params.focal_px is None:
            raise CalibrationError(f"{cal.source}: rail-gauge needs rail marks at two or more distances, or focal_px")
        self.gauge_m = params.gauge_m or (cal.gauge_m if cal else 1.435)
        self.use_frame_rails = params.use_frame_rails
        self._counts = {"gauge_from_rails": 0, "gauge_from_marks": 0, "no_gauge": 0}
        self.compensate = params.compensate
        self.mark_gauge = MarkGauge(cal.marks) if marked else None
        self.range_m = (float(cal.marks.distances.min()), float(cal.marks.distances.max())) if marked else None
        if params.focal_px is not None:
            self.a, self.b = params.focal_px * self.gauge_m, 0.0
        else:
            # d = a / g + b, least squares over the marks.
            g = self.mark_gauge.gauges
            design = np.stack([1.0 / g, np.ones_like(g)], axis=1)
            (self.a, self.b), *_ = np.linalg.lstsq(design, self.mark_gauge.distances, rcond=None)

    def gauge_px(self, v: np.ndarray, rails: Rails | None) -> np.ndarray:
        """Gauge at each row: the frame's rails where the finder found them at that row (not
        where it extrapolated them; they moved with the picture), else the marks' at the row
        corrected for the frame's pitch (NaN if neither)."""
        return self._or_marks(self.found_gauge_px(v, rails), v, rails)

    def _or_marks(self, found: np.ndarray, v: np.ndarray, rails: Rails | None) -> np.ndarray:
        """``found`` (the found rails' gauge), the marks' where it is NaN."""
        if self.mark_gauge is None:
            return found
        return np.where(np.isnan(found), self.mark_gauge(v - frame_offset(rails, self.compensate)), found)

    def found_gauge_px(self, v: np.ndarray, rails: Rails | None) -> np.ndarray:
        """Gauge measured on the frame's found rails at each row (NaN where they were not found)."""
        if rails is None or not self.use_frame_rails:
            return np.full(len(v), np.nan)
        return rails.found().gauge_px(v)

    def counts(self) -> dict[str, int]:
        """For the manifest: detections whose gauge came from the frame's found rails, from
        the calibration's marks (the rails were not found at their foot row), or from neither."""
        return dict(self._counts)

    def estimate(self, frame: Frame, detections: Detections, rails: Rails | None) -> DistanceEstimates:
        v = detections.foot_points[:, 1]
        found = self.found_gauge_px(v, rails)  # once: taking the found part of the rails is most of the work
        g = self._or_marks(found, v, rails)
        measured = int(np.isfinite(found).sum()) if len(v) else 0
        known = int(np.isfinite(g).sum())
        self._counts["gauge_from_rails"] += measured
        self._counts["gauge_from_marks"] += known - measured
        self._counts["no_gauge"] += len(v) - known
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(g > 0, self.a / g + self.b, np.nan)
        reasons = np.full(len(d), None, dtype=object)
        if self.range_m is not None:
            with np.errstate(invalid="ignore"):
                reasons[(d < self.range_m[0] - 1e-6) | (d > self.range_m[1] + 1e-6)] = REASON_EXTRAPOLATED
        reasons[~(g > 0) | ~(d > 0)] = REASON_ABOVE_HORIZON
        reasons[np.isnan(g)] = REASON_NO_RAILS
        d[reasons == REASON_ABOVE_HORIZON] = np.nan
        return DistanceEstimates("rail-gauge", d, reasons).sanitised()
