"""The ``fuzzyh`` estimator: the FuzzyH method (Symmetry 2025, 17(4), 509), vectorised.

Per foot point (u, v):

1. dh = distance by the full-range matrix (H400-950);
2. Kd = Mamdani inference on (dh, v): five dh sets, five v sets whose breakpoints are the image
   rows of the dh breakpoints, five Kd sets on [0, 1];
3. K = (K1..K5) over the range matrices, from Kd and the position of the point between the
   ranges' end lines (this project's equations; see docs/method.md);
4. distance = y of (sum_i K_i H_i^-1) (u, v, 1), normalised.

On a curve (a calibration with a centre line) the matrices map the ground plane: dh and the
blended point are taken to the track's (lateral, distance along the track) by the calibration's
centre line (:func:`fuzzyh_batch.calibration.calibration.to_track`), and the split between the
ranges compares the ranges' ground Y with the ground Y of the centre line at the breakpoints.

Everything (sets, rules, breakpoints, ranges) comes from the parameters; every table is built
once, in the constructor, so that a call is a short fixed sequence of numpy operations.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

from fuzzyh_batch.calibration import Calibration, NamedMatrix, load_calibration
from fuzzyh_batch.errors import CalibrationError, FuzzyhError, PipelineError
from fuzzyh_batch.estimators.ground import CalibratedParams, check_calibration
from fuzzyh_batch.fuzzy import FuzzyRule, FuzzySet, FuzzySystemError, FuzzyVariable, MamdaniEngine, MamdaniSystem
from fuzzyh_batch.fuzzy.engine import row_offsets
from fuzzyh_batch.motion.compensate import compensated_boxes, frame_offset
from fuzzyh_batch.types import REASON_ABOVE_HORIZON, REASON_EXTRAPOLATED, Detections, DistanceEstimates, Frame, Rails

NAME = "fuzzyh"

# Set names, nearest first. A high foot row v (bottom of the image) is near.
DH_SETS = ("short", "mid-short", "mid", "mid-long", "long")
V_SETS = ("high", "mid-high", "mid", "mid-low", "low")
KD_SETS = ("low", "mid-low", "mid", "mid-high", "high")
# The paper's five rules, one per position along the track: (dh set, v set) -> Kd set.
PAPER_RULES = (
    ("short", "high", "high"),
    ("mid-short", "mid-high", "mid-low"),
    ("mid", "mid", "mid"),
    ("mid-long", "mid-low", "mid-high"),
    ("long", "low", "high"),
)
DEFAULT_KD_SETS = {
    "low": ("trapmf", (0.0, 0.0, 0.1, 0.3)),
    "mid-low": ("trimf", (0.1, 0.3, 0.5)),
    "mid": ("trimf", (0.3, 0.5, 0.7)),
    "mid-high": ("trimf", (0.5, 0.7, 0.9)),
    "high": ("trapmf", (0.7, 0.9, 1.0, 1.0)),
}
HORIZON_MARGIN_PX = 1e-6  # a foot point closer than this to the horizon counts as on it
RANGE_TOLERANCE_M = 1e-6  # the calibrated range's ends, closed to within this (as NamedMatrix.in_range)


def default_rules() -> list[tuple[str, str, str]]:
    """The 25 default rules: the paper's five where dh and v agree; where they disagree, the
    rule of v's position (v is exact at the marks; dh carries the full-range matrix's error)."""
    by_v = {v: kd for _, v, kd in PAPER_RULES}
    return [(dh, v, by_v[v]) for dh in DH_SETS for v in V_SETS]


# ---------------------------------------------------------------- parameters


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class MembershipParams(_Model):
    shape: Literal["trimf", "trapmf"] = Field(description="scikit-fuzzy membership function: trimf or trapmf")
    points: list[float] = Field(
        description="breakpoints, non-decreasing, in the variable's unit: a, b, c for trimf; a, b, c, d for trapmf"
    )

    @model_validator(mode="after")
    def _check(self):
        FuzzySet("set", self.shape, tuple(self.points))  # raises FuzzySystemError (a ValueError)
        return self


def _five_increasing(values):
    if values is not None and any(b <= a for a, b in zip(values, values[1:])):
        raise ValueError(f"must be strictly increasing, got {list(values)}")
    return values


class DhParams(_Model):
    universe_m: tuple[float, float] = Field((300.0, 1100.0), description="universe of dh [low, high], metres")
    resolution_m: float = Field(
        10.0, gt=0, description="spacing of the universe points, metres (set breakpoints are always added: the sets are exact)"
    )
    breakpoints_m: tuple[float, float, float, float, float] = Field(
        (500.0, 600.0, 700.0, 800.0, 900.0),
        description="peaks of the five default dh sets short..long (trapezoids at the ends, triangles between), metres",
    )
    sets: dict[str, MembershipParams] | None = Field(
        None, description="explicit dh sets by name (metres), replacing the five default ones"
    )

    _increasing = field_validator("breakpoints_m")(_five_increasing)


class VParams(_Model):
    universe_px: tuple[float, float] | None = Field(
        None, description="universe of the foot row v [low, high], pixels (default: 0 to the image height)"
    )
    resolution_px: float = Field(
        1.0, gt=0, description="spacing of the universe points, pixels (set breakpoints are always added: the sets are exact)"
    )
    breakpoints_m: tuple[float, float, float, float, float] | None = Field(
        None,
        description="distances whose image rows (by the range matrices) are the peaks of the five default v sets "
        "high..low, metres (default: the dh breakpoints)",
    )
    sets: dict[str, MembershipParams] | None = Field(
        None, description="explicit v sets by name (image rows, pixels), replacing the five default ones"
    )

    _increasing = field_validator("breakpoints_m")(_five_increasing)


class KdParams(_Model):
    resolution: float = Field(0.01, gt=0, description="spacing of the points of the Kd universe [0, 1] (unitless)")
    sets: dict[str, MembershipParams] = Field(
        default_factory=lambda: {k: MembershipParams(shape=s, points=list(p)) for k, (s, p) in DEFAULT_KD_SETS.items()},
        description="Kd sets by name, on [0, 1] (unitless)",
    )


class RuleParams(_Model):
    dh: str = Field(description="dh set name")
    v: str = Field(description="v set name")
    kd: str = Field(description="Kd set name the rule concludes")


class FuzzyhParams(CalibratedParams):
    full_range: str | None = Field(
        None, description="name of the matrix that gives dh, e.g. H400-950 (default: the calibration's full-range one)"
    )
    ranges: list[str] | None = Field(
        None,
        description="names of the range matrices blended by K, e.g. [H400-600, H500-700, ...] (default: every "
        "range matrix of the calibration); at most two may overlap anywhere, with no gap between them",
    )
    dh: DhParams = Field(default_factory=DhParams, description="the dh input (distance by the full-range matrix, metres)")
    v: VParams = Field(default_factory=VParams, description="the v input (foot row, pixels)")
    kd: KdParams = Field(default_factory=KdParams, description="the Kd output (unitless, [0, 1])")
    rules: list[RuleParams] | None = Field(
        None,
        description="the rules (dh set AND v set -> Kd set), replacing the default 25 (the paper's five plus one "
        "per other pair: see docs/method.md); they must fire for every input pair",
    )

    @model_validator(mode="after")
    def _consistent(self, info: ValidationInfo):
        """Build the system against the calibration now, so that a pipeline check reports an
        unknown set, uncovered inputs or bad ranges on this stage before any frame is read."""
        cal = check_calibration(self.calibration, info)
        if cal is not None:
            try:
                components(self, cal)
            except FuzzyhError as exc:
                raise ValueError(str(exc)) from None
        return self


# ---------------------------------------------------------------- building the system


def row_at(ranges: list[NamedMatrix], fallback: NamedMatrix, distance_m: float) -> float:
    """Image row of the track centre line at a distance, by the range matrix whose range holds
    it (nearest centre), else by ``fallback``."""
    holding = [m for m in ranges if m.range_m[0] <= distance_m <= m.range_m[1]]
    m = min(holding, key=lambda m: abs(m.centre_m - distance_m)) if holding else fallback
    return float(m.project([[0.0, distance_m]])[0, 1])


def _explicit(sets: dict[str, MembershipParams]) -> list[FuzzySet]:
    return [FuzzySet(name, s.shape, tuple(s.points)) for name, s in sets.items()]


def build_system(params: FuzzyhParams, cal: Calibration, ranges: list[NamedMatrix], full: NamedMatrix) -> MamdaniSystem:
    """The Mamdani system the parameters describe, for this calibration."""
    lo, hi = params.dh.universe_m
    b = params.dh.breakpoints_m
    if params.dh.sets is not None:
        dh_sets = _explicit(params.dh.sets)
    else:
        if not lo <= b[0] < b[-1] <= hi:
            raise FuzzySystemError(f"dh.breakpoints_m {list(b)} must lie inside dh.universe_m [{lo:g}, {hi:g}]")
        dh_sets = [
            FuzzySet(DH_SETS[0], "trapmf", (lo, lo, b[0], b[1])),
            FuzzySet(DH_SETS[1], "trimf", (b[0], b[1], b[2])),
            FuzzySet(DH_SETS[2], "trimf", (b[1], b[2], b[3])),
            FuzzySet(DH_SETS[3], "trimf", (b[2], b[3], b[4])),
            FuzzySet(DH_SETS[4], "trapmf", (b[3], b[4], hi, hi)),
        ]
    dh = FuzzyVariable.on_grid("dh", lo, hi, params.dh.resolution_m, dh_sets)

    vlo, vhi = params.v.universe_px or (0.0, float(cal.image_size[1]))
    if params.v.sets is not None:
        v_sets = _explicit(params.v.sets)
    else:
        rows = [row_at(ranges, full, d) for d in (params.v.breakpoints_m or b)]  # near (large v) first
        if any(r2 >= r1 for r1, r2 in zip(rows, rows[1:])) or not (vlo < rows[-1] and rows[0] < vhi):
            raise FuzzySystemError(
                f"the rows of the v breakpoints ({', '.join(f'{r:.2f}' for r in rows)}) must decrease with distance "
                f"and lie inside the v universe [{vlo:g}, {vhi:g}]"
            )
        r = rows
        v_sets = [
            FuzzySet(V_SETS[0], "trapmf", (r[1], r[0], vhi, vhi)),
            FuzzySet(V_SETS[1], "trimf", (r[2], r[1], r[0])),
            FuzzySet(V_SETS[2], "trimf", (r[3], r[2], r[1])),
            FuzzySet(V_SETS[3], "trimf", (r[4], r[3], r[2])),
            FuzzySet(V_SETS[4], "trapmf", (vlo, vlo, r[4], r[3])),
        ]
    v = FuzzyVariable.on_grid("v", vlo, vhi, params.v.resolution_px, v_sets)

    kd = FuzzyVariable.on_grid("kd", 0.0, 1.0, params.kd.resolution, _explicit(params.kd.sets))
    rules = [(r.dh, r.v, r.kd) for r in params.rules] if params.rules is not None else default_rules()
    system = MamdaniSystem((dh, v), kd, tuple(FuzzyRule((a, b_), c) for a, b_, c in rules))
    system.require_coverage()
    return system


# ---------------------------------------------------------------- the estimator


class RangeBlend:
    """K over the range matrices, and the blended inverse applied to foot points.

    The end distances of all ranges, sorted, are the breakpoints a < b < ... (400, 500, ...,
    950 m by default). Each breakpoint is the end of some range matrix, which maps the image
    line through that breakpoint's rail marks exactly onto it; a foot point lies beyond
    breakpoint b_k when that matrix puts it at b_k or farther (or above its horizon). Between
    two consecutive breakpoints either one range covers the point (K = 1 for it) or two overlap
    (a lower and an upper one); there the position of the point in the overlap is

        t = a / (a + b),  a = d_upper - near_upper,  b = far_lower - d_lower

    (d_i the point's distance by range matrix i, a and b floored at 0), 0 on the overlap's near
    line and 1 on its far line, and the upper range's weight is the piecewise-linear w(t)
    through (0, 0), (1/2, Kd), (1, 1):  w = Kd min(2t, 1) + (1 - Kd) max(2t - 1, 0).
    K_lower = 1 - w, K_upper = w.

    Everything is linear in the homogeneous foot point p = (u, v, 1) up to the last step, so
    one matrix ``project`` (3, C) gives, per point, every column needed: the numerator and
    homogeneous coordinate of each range inverse, of the full-range inverse, the signed pixel
    distance from the full-range horizon, and num_j - b_k den_j for each breakpoint.

    On a curve (``full.centreline``) the breakpoints are the ground Y of the centre line at the
    ranges' ends, and ``project_x`` (3, R + 1) gives the numerators of X of each range inverse
    (scaled as its Y) and of the full-range one, for the conversion to track coordinates.
    """

    def __init__(self, ranges: list[NamedMatrix], full: NamedMatrix):
        self.ranges = ranges
        near = np.array([m.range_m[0] for m in ranges])
        far = np.array([m.range_m[1] for m in ranges])
        names = [m.name for m in ranges]
        if np.any(np.diff(near) <= 0) or np.any(np.diff(far) <= 0):
            raise PipelineError(f"{NAME}: ranges {names}: each range must start and end beyond the previous one")
        if np.any(near[1:] > far[:-1]):
            i = int(np.flatnonzero(near[1:] > far[:-1])[0])
            raise PipelineError(f"{NAME}: ranges {names[i]} and {names[i + 1]} leave a gap between them")
        if len(ranges) > 2 and np.any(near[2:] < far[:-2]):
            i = int(np.flatnonzero(near[2:] < far[:-2])[0])
            raise PipelineError(f"{NAME}: ranges {names[i]}, {names[i + 1]} and {names[i + 2]} overlap: at most two may")
        self.centreline = full.centreline
        if self.centreline is not None:  # the ranges' ends where the matrices' Y has them: on the ground
            near, far = (self.centreline.to_ground(np.c_[np.zeros(len(e)), e])[:, 1] for e in (near, far))
        self.near, self.far = near, far
        self.breaks = breaks = np.unique(np.concatenate([near, far]))
        r = len(ranges)
        # Per interval s (0 = before the first breakpoint ... len(breaks) = after the last):
        # lower and upper range (equal where one range covers it).
        lower, upper = [], []
        for seg in range(len(breaks) + 1):
            mid = min(max(seg - 1, 0), len(breaks) - 2)
            cover = np.flatnonzero((near <= breaks[mid]) & (far >= breaks[mid + 1]))
            lower.append(int(cover[0]))
            upper.append(int(cover[-1]))
        lower, upper = np.array(lower), np.array(upper)
        self.lower, self.upper = lower, upper
        # Per interval, the columns of q that split and the blend need, in an order that makes
        # each operand one contiguous slice: Y_lo, Y_hi, W_lo, W_hi (for d_lo, d_hi), then
        # Y_lo, W_lo, front and Y_hi, W_hi, front (the blend's two ends; front, the same on
        # both, comes through the blend unchanged).
        front = np.full_like(lower, 2 * r + 2)
        self._columns = np.stack([lower, upper, lower + r, upper + r, lower, lower + r, front, upper, upper + r, front], axis=1)
        self._ends = np.stack([far[lower], near[upper], 2.0 * (lower != upper)], axis=1)  # (S, 3)
        self._outside = np.zeros(len(breaks) + 1, dtype=bool)
        self._outside[[0, -1]] = True
        # Image -> (numerator of y, homogeneous coordinate) of every range inverse, each scaled so
        # its homogeneous coordinate is +1 at a common reference point (the track centre at the
        # middle of the full range): blending then weighs the ranges by K alike.
        ref = full.project([[0.0, full.centre_m]])[0]
        rows, x_rows = [], []
        for m in ranges:
            h = m.H_inv[1:3]
            w = h[1] @ (ref[0], ref[1], 1.0)
            if not w * m.front_sign > 0:
                raise CalibrationError(f"{m.name}: the reference point ({ref[0]:.1f}, {ref[1]:.1f}) is above its horizon")
            rows.append(h / w)
            x_rows.append(m.H_inv[0] / w)
        self.rows = np.array(rows)  # (R, 2, 3)
        self.project_x = np.array([*x_rows, full.H_inv[0]]).T.copy()  # (3, R + 1), used on a curve
        horizon = full.H_inv[2] * full.front_sign
        line = horizon / np.hypot(horizon[0], horizon[1])  # signed pixels from the horizon, + in front
        owner = [int(np.flatnonzero((near == b) | (far == b))[0]) for b in breaks]  # exact at b
        # The calibrated range is closed, to within the rounding of the projection (a point at
        # exactly 400 m can come out 1e-13 short), as NamedMatrix.in_range has it; only the
        # reason depends on that: the same range matrix covers both sides of either end.
        edges = breaks.astype(np.float64).copy()
        edges[0] -= RANGE_TOLERANCE_M
        edges[-1] += RANGE_TOLERANCE_M
        beyond = [self.rows[j, 0] - b * self.rows[j, 1] for j, b in zip(owner, edges)]
        self.project = np.concatenate(
            [self.rows[:, 0], self.rows[:, 1], full.H_inv[1:3], line[None], np.array(beyond)], axis=0
        ).T.copy()  # (3, C)
        self.col_dh, self.col_front, self.col_beyond = 2 * r, 2 * r + 2, 2 * r + 3
        self._signs = _FullRows([-1.0, 1.0])

    def split(self, q: np.ndarray, kd: np.ndarray):
        """For (N, C) projected points and Kd: the interval index, the (N, 10) columns of q
        that the blend needs (see ``_columns``) and the upper weight w."""
        n, c = q.shape
        # Y_j - b_k W_j = W_j (d_j - b_k) >= 0: beyond b_k. Above matrix j's horizon W_j < 0 and
        # the point maps behind the camera (d_j < 0), so it counts as beyond too, as it should.
        seg = np.add.reduce(q[:, self.col_beyond :] >= 0, axis=1)
        at = self._columns.take(seg, axis=0)
        at += row_offsets(n, c, at.shape[1])
        vals = q.ravel().take(at)  # (N, 10): see _columns
        ends = self._ends.take(seg, axis=0)  # far_lo, near_hi, 2 if two ranges overlap there else 0
        ab = vals[:, :2] / vals[:, 2:4] - ends[:, :2]
        ab *= self._signs(n)
        np.maximum(ab, 0.0, out=ab)  # (b, a) = (far_lo - d_lo, d_hi - near_hi), floored at 0
        t2 = ab[:, 1] * ends[:, 2] / (ab[:, 0] + ab[:, 1])  # 2t
        # w = Kd min(2t, 1) + (1 - Kd) max(2t - 1, 0), written with fewer operations
        excess = np.maximum(t2 - 1.0, 0.0)
        w = kd * (t2 - excess - excess) + excess
        return seg, vals, w

    def weights(self, q: np.ndarray, kd: np.ndarray) -> np.ndarray:
        """(N, R) K for each point: sum 1, non-zero only for the ranges that cover it."""
        with np.errstate(divide="ignore", invalid="ignore"):
            seg, _, w = self.split(q, kd)
        k = np.zeros((len(q), len(self.ranges)))
        rows = np.arange(len(q))
        k[rows, self.lower[seg]] = 1.0 - w
        k[rows, self.upper[seg]] += w
        return k


class _FullRows:
    """(n, K) read-only copies of a (K,) row, for any n: numpy is much faster on operands of
    one shape than on broadcast ones (cached for small n: frames keep having few detections)."""

    def __init__(self, row):
        self.row = np.array(row, dtype=np.float64)
        self._by_n: dict[int, np.ndarray] = {}

    def __call__(self, n: int) -> np.ndarray:
        got = self._by_n.get(n)
        if got is None:
            got = np.ascontiguousarray(np.broadcast_to(self.row, (n, len(self.row))))
            got.setflags(write=False)
            if n <= 64:
                if len(self._by_n) >= 64:
                    self._by_n.clear()
                self._by_n[n] = got
        return got


def components(params: FuzzyhParams, cal: Calibration) -> tuple[NamedMatrix, MamdaniSystem, RangeBlend]:
    """The full-range matrix, the Mamdani system and the range blend the parameters describe."""
    full = cal.matrix(params.full_range)
    ranges = [cal.matrix(n) for n in params.ranges] if params.ranges is not None else cal.range_matrices()
    ranges = sorted(ranges, key=lambda m: m.range_m)
    if not ranges:
        where = f"{cal.source}: " if cal.source else ""
        raise CalibrationError(f"{where}no range matrices; calibrate with the range matrices (--range)")
    try:
        system = build_system(params, cal, ranges, full)
    except FuzzySystemError as exc:
        raise PipelineError(f"{NAME}: {exc}") from None
    return full, system, RangeBlend(ranges, full)


class FuzzyhEstimator:
    """FuzzyH: range matrices blended by weights from Mamdani inference on (dh, v)."""

    def __init__(self, params: FuzzyhParams):
        self.calibration = load_calibration(params.calibration)
        self.full, self.system, self.blend = components(params, self.calibration)
        self.engine = MamdaniEngine(self.system)
        self.compensate = params.compensate
        blend = self.blend
        self.centreline = blend.centreline
        self.range_m = (float(blend.ranges[0].range_m[0]), float(blend.ranges[-1].range_m[1]))
        # Boxes (x1, y1, x2, y2) straight to the projected columns: the foot point is
        # ((x1 + x2) / 2, y2), so q = xyxy @ (foot @ project[:2]) + project[2].
        foot = np.array([[0.5, 0.0], [0.0, 0.0], [0.5, 0.0], [0.0, 1.0]])
        self._box_project = foot @ blend.project[:2]
        self._box_offset = _FullRows(blend.project[2])
        self._reasons = np.where(blend._outside, REASON_EXTRAPOLATED, None).astype(object)
        self._ok_above = _FullRows([0.0, 0.0, HORIZON_MARGIN_PX])  # Y, W, front

    def project(self, uv) -> np.ndarray:
        """(N, C) projected columns of (N, 2) foot points (see :class:`RangeBlend`)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return np.concatenate([uv, np.ones((len(uv), 1))], axis=1) @ self.blend.project

    def distances(self, uv):
        """(metres, ok, interval, Kd) for (N, 2) foot points in the image the matrices map (see
        :meth:`fuzzyh_batch.calibration.Calibration.to_ideal`); metres NaN where not ok (at or
        above the horizon, behind the camera)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        with np.errstate(divide="ignore", invalid="ignore"):
            d, ok, seg, kd = self._distances(self.project(uv), uv[:, 1], self._project_x(uv))
        return d, np.ones(len(d), dtype=bool) if ok is None else ok, seg, kd

    def _project_x(self, uv: np.ndarray) -> np.ndarray | None:
        """On a curve, the (N, R + 1) X numerators of (N, 2) foot points (see RangeBlend)."""
        if self.centreline is None:
            return None
        return np.concatenate([uv, np.ones((len(uv), 1))], axis=1) @ self.blend.project_x

    def _distances(self, q: np.ndarray, v: np.ndarray, qx: np.ndarray | None = None):
        """(metres, ok or None when all are, interval, Kd) for (N, C) projected points (and on
        a curve their (N, R + 1) X numerators ``qx``)."""
        b = self.blend
        dh = q[:, b.col_dh] / q[:, b.col_dh + 1]
        if qx is not None:  # on a curve: the full-range matrix's ground point, to its chainage
            dh = self.centreline.to_track(np.c_[qx[:, -1] / q[:, b.col_dh + 1], dh])[:, 1]
        kd = self.engine.defuzzify(self.engine.output_cuts(dh, v))
        seg, vals, w = b.split(q, kd)
        lo = vals[:, 4:7]
        # (num, den) of sum_i K_i H_i^-1 (u, v, 1), and the pixels from the full-range horizon
        blended = lo + w[:, None] * (vals[:, 7:] - lo)
        d = blended[:, 0] / blended[:, 1]
        if qx is not None:  # on a curve: X blended alike, the ground point to its chainage
            rows = np.arange(len(qx))
            x_lo = qx[rows, b.lower[seg]]
            x = x_lo + w * (qx[rows, b.upper[seg]] - x_lo)
            d = self.centreline.to_track(np.c_[x / blended[:, 1], d])[:, 1]
        # ok: in front of the full-range horizon, W > 0 and Y > 0 (so d > 0)
        ok = np.greater(blended, self._ok_above(len(blended)))
        if np.logical_and.reduce(ok, axis=None):
            return d, None, seg, kd
        ok = ok.all(axis=1)
        d[~ok] = np.nan
        return d, ok, seg, kd

    def estimate(self, frame: Frame, detections: Detections, rails: Rails | None) -> DistanceEstimates:
        xyxy = compensated_boxes(detections.xyxy, frame_offset(rails, self.compensate))
        qx = None
        if self.calibration.corrects_distortion or self.centreline is not None:  # undistorted, or on a curve
            uv = self.calibration.to_ideal(np.stack([(xyxy[:, 0] + xyxy[:, 2]) * 0.5, xyxy[:, 3]], axis=1))
            q, v, qx = self.project(uv), uv[:, 1], self._project_x(uv)
        else:
            q = xyxy @ self._box_project
            q += self._box_offset(len(q))
            v = xyxy[:, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            metres, ok, seg, _ = self._distances(q, v, qx)
        reasons = self._reasons.take(seg)
        if ok is not None:
            reasons[~ok] = REASON_ABOVE_HORIZON
        return DistanceEstimates(NAME, metres, reasons)
