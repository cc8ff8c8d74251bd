"""How far the camera has pitched against its calibration, measured on the rails near it.

On a plane, the gauge in pixels between the two rails is linear in the image row:
``g(v) = k (v - v0)``, zero at the row ``v0`` where the rails meet (their vanishing point, on
the horizon of the track plane under the camera). Near the camera the rails are wide and seen
on hundreds of rows: their centres, measured on the image across each rail around the finder's
polylines (an intensity centroid, a few hundredths of a pixel on each row), give that line, and
``v0``, to a hundredth of a pixel or two in every frame. The calibration's rail marks give the
same line for the camera as calibrated (on a curve, where the gauge along a row is not that
line, the calibrated rails' gauge on the frame's own rows, fitted alike: ``GaugeLaw.reference``).
A small pitch of the camera shifts the whole image by
about ``f x angle`` rows: the rails' line moves by it, and so does every foot point. So

    pitch_offset_px = v0(frame) - v0(calibration)

(``Rails.pitch_offset_px``: + = the scene appears lower, the camera pitched up), and a foot
row corrected for the pitch is ``v - pitch_offset_px``. Both ``k`` and ``v0`` are fitted in
every frame: a camera that bounces changes ``k`` (``k = gauge / height`` on a level track) but
not ``v0``, so the offset stays a pure pitch measure. See docs/method.md (camera motion).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import Field

from fuzzyh_batch.calibration import Calibration, RailMarks
from fuzzyh_batch.calibration.marks import load_track_marks
from fuzzyh_batch.errors import CalibrationError, StageError
from fuzzyh_batch.params import InputPath, StageParams
from fuzzyh_batch.rails.marks_rails import load_rail_calibration
from fuzzyh_batch.rails.ridge import working_image
from fuzzyh_batch.types import Frame, Rails

# Why a frame's rails carry no pitch offset (Rails.pitch_reason); "held" carries the last one.
PITCH_HELD = "held"  # no measurement in this frame: the last one, a few frames old
PITCH_NO_RAILS = "no_rails"  # the rail finder found no rails
PITCH_FEW_ROWS = "few_near_rows"  # the rails are not known on enough rows near the camera
PITCH_POOR_FIT = "poor_fit"  # the near rails do not follow a plane's gauge law
PITCH_FROM_MARKS = "from_marks"  # the rails are where the calibration puts them (static finder)
PITCH_REASONS = (PITCH_HELD, PITCH_NO_RAILS, PITCH_FEW_ROWS, PITCH_POOR_FIT, PITCH_FROM_MARKS)
MAX_HALF_WINDOW_PX = 24  # the centroid's window: at most this many pixels each side of a rail
WINDOW_MARGIN_PX = 1.0  # the centroid's window: the rail and this much each side
CENTROID_STEPS = 3  # the window re-centred on the centroid so many times
BACKGROUND_GAP_PX = 1.0  # between the window and the background pixels beyond it (the tails of the blur)


class MotionParams(StageParams):
    """The pipeline's ``motion:`` section: measuring the camera's pitch on the rails."""

    pitch: Literal["rails", "none"] = Field(
        "rails",
        description="rails: measure each frame's pitch offset on the rails near the camera (needs a rail finder and a "
        "calibration); none: do not (the csv column stays empty, no estimator compensates)",
    )
    calibration: InputPath | None = Field(
        None,
        description="calibration or rail marks file of the camera as mounted: where the rails are when it has not "
        "pitched (default: the rail finder's calibration, else the first compensating estimator's)",
    )
    hold_frames: int = Field(
        5, ge=0, description="frames without a measurement that keep the last one (reason 'held'), then none, frames"
    )
    min_gauge_px: float = Field(
        15.0, gt=2, description="rows where the rails are at least this far apart count as near the camera, pixels"
    )
    min_rows: int = Field(40, ge=5, description="near rows the rails must be known on for a measurement, rows")
    row_step: int = Field(
        2,
        ge=1,
        description="measure the rails' centres on every row_step-th near row (the straight gauge law is fitted over "
        "hundreds of rows: every second one costs half and loses almost nothing), rows",
    )
    max_residual_px: float = Field(
        0.6,
        gt=0,
        description="largest RMS gauge residual of the near rails about their straight gauge law, pixels: beyond, "
        "the near track is not one plane (a gradient change, a bump) or the rails are not the rails ('poor_fit')",
    )
    rail_centres: Literal["image", "polylines"] = Field(
        "image",
        description="image: measure each near rail's centre on the frame, across the rail around the finder's polyline "
        "(an intensity centroid: a few hundredths of a pixel); polylines: take the finder's polylines as they are",
    )
    rail_width_m: float = Field(0.072, gt=0, description="width of the rail head seen from above (the centroid's window), metres")
    max_slope_change: float = Field(
        0.05,
        gt=0,
        lt=1,
        description="largest relative change of the gauge law's slope against the calibration, fraction: the slope is "
        "gauge / height above the rails' plane, so a bounce of a few centimetres changes it by a percent or two; more "
        "means the rails in view lie on another plane than the one under the camera (a gradient change just ahead), "
        "other rails, or another camera's calibration ('poor_fit')",
    )


@dataclass(frozen=True)
class GaugeLaw:
    """``g(v) = slope * (v - vanishing_row)``: the gauge in pixels between the rails at row v.

    On a curve (``rows`` and ``gauges`` set: the calibrated rails' gauge along each image row,
    :meth:`fuzzyh_batch.calibration.Calibration.rail_gauges_by_row`) the gauge is not linear in
    the row, and a line fitted to it depends on the rows it is fitted over: :meth:`reference`
    fits it over the rows the frame's fit used, so that the two are compared like for like."""

    slope: float
    vanishing_row: float
    rows: np.ndarray | None = field(default=None, compare=False)
    gauges: np.ndarray | None = field(default=None, compare=False)

    @classmethod
    def from_calibration(cls, cal: Calibration, min_gauge_px: float) -> "GaugeLaw":
        """:meth:`from_marks` of a calibration's marks, with the calibrated rails' gauge by
        row when the calibration is of a curve."""
        law = cls.from_marks(cal.marks, min_gauge_px)
        if cal.centreline is None:
            return law
        rows, gauges = cal.rail_gauges_by_row()
        return cls(law.slope, law.vanishing_row, rows, gauges)

    def reference(self, v: np.ndarray) -> tuple[float, float]:
        """(vanishing_row, slope) of the camera as calibrated, for a frame's law fitted on rows v."""
        if self.rows is None:
            return self.vanishing_row, self.slope
        g = np.interp(v, self.rows, self.gauges, left=np.nan, right=np.nan)
        ok = np.isfinite(g)
        if ok.sum() < 2:
            return self.vanishing_row, self.slope
        slope, intercept = _line(v[ok], g[ok])
        return -intercept / slope, slope

    @classmethod
    def from_marks(cls, marks: RailMarks, min_gauge_px: float) -> "GaugeLaw":
        """The law of the calibration's marks near the camera (those at least ``min_gauge_px``
        apart; the two nearest when fewer are)."""
        rows = np.array([(m.left[1] + m.right[1]) / 2.0 for m in marks.marks])
        gauges = np.array([m.right[0] - m.left[0] for m in marks.marks])
        order = np.argsort(-gauges)
        near = order[gauges[order] >= min_gauge_px]
        if len(near) < 2:
            near = order[:2]
        if len(near) < 2 or np.ptp(rows[near]) <= 0:
            raise ValueError("the calibration needs rail marks at two or more distances to measure the pitch")
        slope, intercept = np.polyfit(rows[near], gauges[near], 1)
        if not slope > 0:
            raise ValueError("the calibration's rail marks do not come closer together with distance")
        return cls(float(slope), float(-intercept / slope))


@dataclass(frozen=True)
class PitchFit:
    """One frame's near-rail gauge law: its vanishing row, slope, RMS residual, rows used
    (their number, and the rows themselves)."""

    vanishing_row: float
    slope: float
    residual_px: float
    rows: int
    used: np.ndarray | None = field(default=None, compare=False, repr=False)


def near_rows(rails: Rails, min_gauge_px: float) -> np.ndarray:
    """The image rows where both rails were found (not extrapolated) and are at least
    ``min_gauge_px`` apart."""
    rails = rails.found()
    top, bottom = math.ceil(rails.top_row), math.floor(rails.bottom_row)
    if bottom < top:
        return np.zeros(0)
    v = np.arange(top, bottom + 1, dtype=np.float64)
    g = rails.gauge_px(v)
    return v[np.isfinite(g) & (g >= min_gauge_px)]


def rail_centres(image: np.ndarray, rails: Rails, v: np.ndarray, rail_width_m: float) -> np.ndarray:
    """(N, 2) centres of the left and right rail at rows v, measured on the image: the centroid
    of each rail's contrast across it, in a window as wide as the rail and ``WINDOW_MARGIN_PX``
    each side, over a background line fitted to the two pixels beyond the window each side (a
    sleeper crossing the row is background). The window is centred on the finder's polyline,
    then on the centroid, ``CENTROID_STEPS`` times, its end pixels weighted by their share in
    it: centred on the rail, it cuts the rail's profile (and what the optics spread of it)
    symmetrically, so the centroid of the pixel values is the rail's centre whatever its
    sub-pixel position and blur, and the window can stay narrow (little of the background's
    noise in it). NaN where the window leaves the image, the contrast is not clearly above the
    background's scatter, the two rails' contrasts have opposite signs, or the centre is more
    than 1.5 px from the polyline.

    The sums over a window's pixels are products of its weights with the columns 1, o, o^2
    (o: the pixel's offset from where the row's samples start), of the pixel values and of o
    times them: the background line and the centroid follow from those moments, half the
    array operations of computing them pixel by pixel."""
    h, w = image.shape[:2]
    ul, ur = rails.u_at(v)
    u = np.concatenate([ul, ur])  # both rails in one pass
    rows = np.concatenate([v, v]).astype(np.int64)
    half = np.minimum(np.tile((ur - ul) * (rail_width_m / rails.gauge_m), 2) / 2.0 + WINDOW_MARGIN_PX, MAX_HALF_WINDOW_PX)
    reach = int(np.ceil(np.nan_to_num(half, nan=0.0).max())) + 5  # the window's travel and the background beyond
    offsets = np.arange(-reach, reach + 1, dtype=np.float64)
    start = np.rint(np.nan_to_num(u, nan=-1e6))
    inside = (start - reach >= 0) & (start + reach < w)
    cols = np.clip(start[:, None] + offsets[None, :], 0, w - 1).astype(np.int64)
    values = image[rows[:, None], cols].astype(np.float64)
    # Positions from each row's ``start`` (o, whole pixels): every pixel-weighted sum below is
    # a product with the columns 1, o, o^2.
    powers = np.stack([np.ones_like(offsets), offsets, offsets * offsets], axis=1)  # (width, 3)
    low, high = offsets - 0.5, offsets + 0.5  # each pixel's edges

    def share(lo, hi):  # of each pixel inside [lo, hi] (per row, from start)
        part = np.minimum(high, hi[:, None])
        part -= np.maximum(low, lo[:, None])
        return np.minimum(np.maximum(part, 0.0, out=part), 1.0, out=part)

    centre = np.where(inside, u, start) - start
    gap = BACKGROUND_GAP_PX
    with np.errstate(invalid="ignore", divide="ignore"):
        for _ in range(CENTROID_STEPS):
            lo, hi = centre - half, centre + half
            weight = share(lo, hi)
            # the background beyond the window each side: [lo - gap - 2, lo - gap], [hi + gap, hi + gap + 2]
            back = share(lo - gap - 2.0, hi + gap + 2.0)
            back -= share(lo - gap, hi + gap)
            b0, b1, b2 = (back @ powers).T
            by, boy = ((back * values) @ powers[:, :2]).T
            w0, w1, w2 = (weight @ powers).T
            wy, woy = ((weight * values) @ powers[:, :2]).T
            # the background line y = ym + slope (o - om), least squares over its pixels (weighted)
            om, ym = b1 / b0, by / b0
            sxy = boy - b1 * ym
            slope = sxy / (b2 - b1 * om)
            # the window's contrast above that line: its sum, and its first moment
            total = wy - ym * w0 - slope * (w1 - om * w0)
            first = woy - ym * w1 - slope * (w2 - om * w1)
            centre = first / total
            centre = np.where(np.isfinite(centre), centre, 0.0)
    byy = np.einsum("ij,ij->i", back * values, values)
    noise = np.sqrt(np.maximum((byy - by * ym) - slope * sxy, 0.0) / np.maximum(b0 - 2.0, 1.0))
    clear = np.abs(total) > 4.0 * np.maximum(noise, 0.5) * np.sqrt(w0)
    centre = centre + start
    ok = inside & clear & (np.abs(centre - u) <= 1.5)
    centre = np.where(ok, centre, np.nan)
    n = len(v)
    same = np.sign(total[:n]) == np.sign(total[n:])  # one polarity for both rails
    return np.stack([np.where(same, centre[:n], np.nan), np.where(same, centre[n:], np.nan)], axis=1)


def fit_gauge_law(v: np.ndarray, g: np.ndarray, min_rows: int) -> PitchFit | None:
    """The straight gauge law g = slope * (v - vanishing_row) of gauges g at rows v: least
    squares, then again without the rows more than three robust standard deviations off (a
    person on a rail, a sleeper taken for it), up to three times. None on fewer than
    ``min_rows`` rows."""
    ok = np.isfinite(g)
    v, g = v[ok], g[ok]
    if len(v) < min_rows or np.ptp(v) <= 0:
        return None
    keep = np.ones(len(v), dtype=bool)
    for _ in range(3):
        slope, intercept = _line(v[keep], g[keep])
        residual = np.abs(g - (slope * v + intercept))
        new = residual <= max(3.0 * 1.4826 * np.median(residual[keep]), 0.02)
        if new.sum() < min_rows or np.array_equal(new, keep):
            break
        keep = new
    slope, intercept = _line(v[keep], g[keep])
    if not slope > 0:
        return None
    rms = float(np.sqrt(np.mean((g[keep] - (slope * v[keep] + intercept)) ** 2)))
    return PitchFit(float(-intercept / slope), float(slope), rms, int(keep.sum()), v[keep])


def _line(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(slope, intercept) of the least-squares line y = slope x + intercept."""
    xm, ym = x.mean(), y.mean()
    dx = x - xm
    slope = float(dx @ (y - ym) / (dx @ dx))
    return slope, float(ym - slope * xm)


def near_gauges(rails: Rails, params: MotionParams, image: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(rows, gauges in pixels) of the rails near the camera: measured on the image around the
    polylines (``rail_centres``) when there is an image and ``params.rail_centres`` is
    ``image``, else the polylines' own."""
    v = near_rows(rails, params.min_gauge_px)
    if params.row_step > 1:  # the nearest row kept: the lever of the fit is the whole span
        v = v[::-1][:: params.row_step][::-1]
    if image is not None and params.rail_centres == "image" and len(v):
        centres = rail_centres(image, rails, v, params.rail_width_m)
        return v, centres[:, 1] - centres[:, 0]
    return v, rails.gauge_px(v)


@dataclass(frozen=True)
class PitchEstimate:
    """A frame's pitch offset (pixels; None when unknown) and why it is what it is (None: measured)."""

    offset_px: float | None
    reason: str | None = None


class RailPitch:
    """The pitch of one recording's frames, frame after frame: measured on each frame's near
    rails, else the last measurement for up to ``hold_frames`` frames, else unknown. Built
    fresh for every recording (the hold is state). ``counts`` tallies the frames by outcome
    (``measured``, ``held`` or the reason there is none), for the run's manifest."""

    def __init__(self, law: GaugeLaw, params: MotionParams, image_size: tuple[int, int] | None = None):
        self.law = law
        self.params = params
        self.image_size = image_size  # of the calibration: frames must match it
        self.counts: Counter = Counter()
        self._last: float | None = None
        self._age = 0  # frames since the last measurement

    @classmethod
    def from_params(cls, params: MotionParams) -> "RailPitch":
        """From the pipeline's motion section (its calibration must be set)."""
        cal = load_rail_calibration(params.calibration)  # None for a rail marks file
        marks = cal.marks if cal is not None else load_track_marks(params.calibration)  # read once
        try:
            if cal is not None:
                law = GaugeLaw.from_calibration(cal, params.min_gauge_px)
            else:
                law = GaugeLaw.from_marks(marks, params.min_gauge_px)
        except ValueError as exc:
            raise CalibrationError(f"{params.calibration}: {exc}") from None
        return cls(law, params, tuple(marks.image_size))

    def frame(self, frame: Frame, rails: Rails | None) -> PitchEstimate:
        """:meth:`measure` for a frame of the recording, on its image (checked against the
        calibration's image size)."""
        if self.image_size is not None and (frame.width, frame.height) != self.image_size:
            raise StageError(
                f"{self.params.calibration}: motion: image_size {list(self.image_size)} in the calibration does not "
                f"match the frames ({frame.width}x{frame.height})"
            )
        return self.measure(rails, frame.image if frame.image.ndim == 2 else working_image(frame))

    def measure(self, rails: Rails | None, image: np.ndarray | None = None) -> PitchEstimate:
        """This frame's estimate, set on its rails (``pitch_offset_px``, ``pitch_reason``), and
        counted. With the frame's (grey) image the near rails' centres are measured on it,
        without on the polylines. Rails whose finder already set either are taken as they are
        (a finder that measures the pitch its own way, or knows its rails say nothing of it). A
        frame without rails has no estimate: nothing would carry a held one to the estimators."""
        estimate = self._measure(rails, image)
        self.counts["measured" if estimate.reason is None else estimate.reason] += 1
        return estimate

    def _measure(self, rails: Rails | None, image: np.ndarray | None) -> PitchEstimate:
        if rails is not None and (rails.pitch_offset_px is not None or rails.pitch_reason is not None):
            if rails.pitch_offset_px is not None and rails.pitch_reason is None:
                self._last, self._age = rails.pitch_offset_px, 0
            return PitchEstimate(rails.pitch_offset_px, rails.pitch_reason)
        if rails is None:  # nothing to carry a held value to the estimators
            self._age += 1
            return PitchEstimate(None, PITCH_NO_RAILS)
        estimate = self._estimate(rails, image)
        if estimate.reason is None:
            self._last, self._age = estimate.offset_px, 0
        else:
            self._age += 1
            if self._last is not None and self._age <= self.params.hold_frames:
                estimate = PitchEstimate(self._last, PITCH_HELD)
        rails.pitch_offset_px, rails.pitch_reason = estimate.offset_px, estimate.reason
        return estimate

    def _estimate(self, rails: Rails, image: np.ndarray | None) -> PitchEstimate:
        p = self.params
        fit = fit_gauge_law(*near_gauges(rails, p, image), max(5, math.ceil(p.min_rows / p.row_step)))
        if fit is None:
            return PitchEstimate(None, PITCH_FEW_ROWS)
        vanishing_row, slope = self.law.reference(fit.used)
        if fit.residual_px > p.max_residual_px or abs(fit.slope / slope - 1.0) > p.max_slope_change:
            return PitchEstimate(None, PITCH_POOR_FIT)
        return PitchEstimate(fit.vanishing_row - vanishing_row)
