"""The ``rail-gauge`` estimator: distance from the gauge in pixels between the rails at the foot row.

The rails are gauge_m apart, so at depth Z they are g = f * gauge_m / Z pixels apart. Distance
along the track is then d = a / g + b: with ``focal_px`` set, a = focal_px * gauge_m and b = 0;
otherwise a and b are fitted (least squares) to the calibration's rail marks, which also takes
up the camera's pitch and height (on a flat straight track d is exactly a / g + b).

The gauge at the foot row comes from the frame's rails when the rail finder found them at that
row (rows it only extrapolated do not count, nor rows where one rail was hidden and follows
the other, above ``Rails.gauge_top_row``: their gauge is the finder's model, not a
measurement), else from the calibration's marks: g is linear in the image row on a flat track, so it is
interpolated linearly between the marks (and extrapolated from the two end marks beyond them),
at the foot row corrected for the frame's pitch (``compensate``; the frame's own rails moved
with the picture and need no correction).

Where the foot row lies beside a detected person (from a row above the box's top to
``person_margin_rows`` below its bottom, where the box reaches within half a gauge of the
rails), the found rails there are not trusted as they stand: a warm body just inside or
outside a rail pulls its ridge aside, and a finder's smoothing along the rail carries that
a few rows on, so the found rails at a person's feet flare by up to a pixel (on
``approach``, 10-15 % of the gauge at 550-700 m). The ``clear_rows`` found rows nearest the
feet that lie beside no one (of those whose gauge is within ``clear_span`` times the foot
row's: the same stretch of track) are compared with the marks (corrected for the frame's
pitch): where their median gauge is within MARKS_AGREE of the marks', the track there is
where the marks put it, and the marks' gauge stands for the feet; where it is not (a grade
or a curve the marks were not taken on), the found gauge at the foot row stands, as
without people (so it does with too few clear rows, or without marks).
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


CLEAR_MIN_ROWS = 6  # found rows clear of people that tell whether the rails near the feet follow the marks
MARKS_AGREE = 0.02  # ... they do where their gauge is this close to the marks' (median; per row they scatter 1 %)


class RailGaugeParams(Compensated):
    calibration: CalibrationFile | None = Field(
        None, description="calibration file: its rail marks give the gauge-to-distance law and the gauge where the frame has no rails"
    )
    focal_px: float | None = Field(None, gt=0, description="focal length, pixels: d = focal_px * gauge_m / gauge_px (default: fitted to the marks)")
    gauge_m: float | None = Field(None, gt=0, description="distance between the rails, metres (default: the calibration's, else 1.435)")
    use_frame_rails: bool = Field(True, description="measure the gauge on the frame's rails where they are found")
    clear_rows: int = Field(
        12, ge=CLEAR_MIN_ROWS, description="at the feet of a person beside the rails: found rows clear of people, nearest the feet, compared with the marks ..."
    )
    clear_span: float = Field(3.0, gt=1.0, description="... of those whose gauge is within this factor of the foot row's")
    person_margin_rows: float = Field(
        4.0, ge=0.0, description="rows below a detection's box that count as beside it where the box reaches the rails"
    )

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
        self.clear_rows = params.clear_rows
        self.clear_span = params.clear_span
        self.person_margin_rows = params.person_margin_rows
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

    def gauge_px(self, v: np.ndarray, rails: Rails | None, boxes: np.ndarray | None = None) -> np.ndarray:
        """Gauge at each row: the frame's rails where the finder found them at that row (not
        where it extrapolated them; they moved with the picture), else the marks' at the row
        corrected for the frame's pitch (NaN if neither). ``boxes`` (N, 4): the frame's
        detections; at a row beside one, the marks' gauge where the found rows clear of
        them follow the marks (see :meth:`found_gauge_px`)."""
        return self._or_marks(self.found_gauge_px(v, rails, boxes), v, rails)

    def _or_marks(self, found: np.ndarray, v: np.ndarray, rails: Rails | None) -> np.ndarray:
        """``found`` (the found rails' gauge), the marks' where it is NaN."""
        if self.mark_gauge is None:
            return found
        return np.where(np.isnan(found), self.mark_gauge(v - frame_offset(rails, self.compensate)), found)

    def found_gauge_px(self, v: np.ndarray, rails: Rails | None, boxes: np.ndarray | None = None) -> np.ndarray:
        """Gauge measured on the frame's found rails at each row v: NaN where they were not
        found there, and where the row lies beside one of ``boxes`` (N, 4: x1, y1, x2, y2) while
        the found rows clear of them nearby follow the marks (see the module docstring; the
        marks' gauge is taken there)."""
        v = np.asarray(v, dtype=np.float64)
        if rails is None or not self.use_frame_rails or not len(v):
            return np.full(len(v), np.nan)
        found = rails.found()
        out = found.gauge_px(v)
        out[v < found.gauge_top_row] = np.nan  # one rail hidden there: its gauge is not measured
        if boxes is None or not len(boxes) or self.mark_gauge is None or not np.isfinite(out).any():
            return out
        rows = np.arange(math.ceil(found.top_row), math.floor(found.bottom_row) + 1, dtype=np.float64)
        ul, ur = found.u_at(rows)
        gauge = ur - ul
        beside = self._beside(np.asarray(boxes, dtype=np.float64), rows, ul, ur, gauge)
        clear = np.isfinite(gauge) & (gauge > 0) & ~beside & (rows >= found.gauge_top_row)
        at_row = np.clip(np.rint(v - rows[0]).astype(np.int64), 0, len(rows) - 1)
        feet = np.flatnonzero(np.isfinite(out) & beside[at_row])
        if not feet.size:
            return out
        # Each found row's departure from the marks (corrected for the pitch), once for all feet.
        with np.errstate(invalid="ignore"):
            off_marks = np.abs(gauge / self.mark_gauge(rows - frame_offset(rails, self.compensate)) - 1.0)
        for i in feet:
            with np.errstate(invalid="ignore"):
                near = np.flatnonzero(clear & (gauge <= self.clear_span * out[i]) & (gauge >= out[i] / self.clear_span))
            near = near[np.argsort(np.abs(rows[near] - v[i]), kind="stable")[: self.clear_rows]]
            if len(near) < CLEAR_MIN_ROWS:
                continue
            # The rails just clear of the people where the marks put them: so is the track at
            # the feet, and the marks' gauge is the better measure there.
            if np.median(off_marks[near]) <= MARKS_AGREE:
                out[i] = np.nan
        return out

    def _beside(self, boxes, rows, ul, ur, gauge) -> np.ndarray:
        """Rows where a box reaches the rails (within half a gauge outside them), from a row
        above its top down to ``person_margin_rows`` below its bottom."""
        with np.errstate(invalid="ignore"):
            in_rows = (rows[None, :] >= boxes[:, 1:2] - 1.0) & (rows[None, :] <= boxes[:, 3:4] + self.person_margin_rows)
            reach = 0.5 * gauge[None, :]
            in_cols = (boxes[:, 2:3] >= ul[None, :] - reach) & (boxes[:, 0:1] <= ur[None, :] + reach)
        return (in_rows & in_cols).any(axis=0)

    def counts(self) -> dict[str, int]:
        """For the manifest: detections whose gauge came from the frame's found rails, from
        the calibration's marks (the rails were not found at their foot row, or it lies beside
        a person where the rails clear of people follow the marks), or from neither."""
        return dict(self._counts)

    def estimate(self, frame: Frame, detections: Detections, rails: Rails | None) -> DistanceEstimates:
        v = detections.foot_points[:, 1]
        found = self.found_gauge_px(v, rails, detections.xyxy)  # once: taking the found part of the rails is most of the work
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
