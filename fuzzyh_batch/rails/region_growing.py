"""`region-growing`: the paper's rail finder, made to follow the rails from frame to frame.

1. Seeds: the two rails as lines in a strip at the bottom of the frame (strips higher up if
   a rail leaves the image sideways), or where the calibration marks put them.
2. Growing: each rail is followed upwards, a chunk of rows at a time, along its ridge in a
   narrow band around the curve extrapolated from its topmost hits; the chunk grows with
   the gauge in pixels. A rail is lost at a gap longer than ``max_gap_gauges`` gauges
   without ridge, where the rails come closer than ``min_gauge_px``, or where a curve turns
   flatter than MAX_SLOPE px per row.
3. Fit: a robust local quadratic fit u(v) per rail, windows half a gauge tall each side.
4. Ends: where the ridge fades (half its strength), less unsure rows at the end, and only as
   far as both rails agree on the gauge.
5. Next frame: this frame's rails are the prediction. Every row is searched at once in a
   band around it (after measuring the frame's shift if the rails are off it), the far thin
   rows again in a band moved by the near rows' offset where the camera moved; growing above
   the top is retried every few frames. When the rails are lost, the finder starts again
   from seeds in the same frame, and less often while they stay lost.

See docs/rails.md for the equations and the figures.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np
from pydantic import Field

from fuzzyh_batch.rails.checks import (
    continue_hidden_rail,
    gauge_break,
    obstacle_above,
    reaches_towards_vanishing_point,
)
from fuzzyh_batch.rails.common import RidgeFinderParams, ground_reach, rails_with_extrapolation, sign_options
from fuzzyh_batch.rails.curve import RailCurve
from fuzzyh_batch.rails.fit import (
    clip,
    count_true,
    extent_from_bottom,
    gradient,
    interp,
    median,
    nan_to_zero,
    polyfit,
    polyval,
    polyval_at,
    robust_line,
    robust_smooth,
    sharpen_end,
    trim_sparse_top,
)
from fuzzyh_batch.rails.marks_rails import check_image_size, load_rail_marks, rails_from_marks
from fuzzyh_batch.rails.model import GroundMap
from fuzzyh_batch.rails.ridge import ALONG_SIGMAS, Band, RidgeHits, scale_index, search_band, search_bands, working_image
from fuzzyh_batch.rails.seeds import find_seed_pairs
from fuzzyh_batch.types import Frame, Rails


MAX_SLOPE = 4.0  # |du/dv| beyond which a rail is not followed further up
END_MARGIN_ROWS = int(np.ceil(1.5 * ALONG_SIGMAS[0]))
LOOK_ABOVE_ROWS = END_MARGIN_ROWS + 6  # searched above the last frame's top
REFINE_ROWS = 40  # rows below a rail's top searched again around the fit
CONFIRM_PX = 0.35  # an unsure end row is confirmed by a hit this close to the curve, measured on its own
CONFIRM_GAUGE_PX = 16.0  # ... where the rails are at most this far apart (far away, where a row is many metres)
CHECK_ROWS = 12  # a rail's farthest rows checked that way
EXTEND_ROWS = END_MARGIN_ROWS  # rows beyond a rail's (smoothed) end confirmed that way
CONFIRM_SIGMA_FRACTION = 2.0 / 3.0  # of threshold_sigma: a hit that close to a sure prediction needs less strength
GROW_RETRY_FRAMES = 5
NOISE_EVERY_FRAMES = 10
MAX_ACQUIRE_WAIT = 7
SEED_STRIPS = 6  # strips of seed_rows rows tried, from the bottom of the frame up (lower half)
RECENTRE_MIN_PX = 0.05  # the far rows are searched again where the near rows moved them this much
RECENTRE_NEAR_GAUGES = 3.0  # near rows within this many times the far rows' widest gauge tell the move
RECENTRE_MIN_ROWS = 6
RECENTRE_RATIO_MAX = 1.5  # ... when the far rows' own offset is the same way, at most this share of it
THIN_HALF = 8  # half width of the band searched again there: the smallest scale's kernel and the ground beside it
RECENTRE_AGREE_PX = 0.5  # a far row's centre measured again replaces the first only this close to it


class RegionGrowingParams(RidgeFinderParams):
    seed_rows: int = Field(40, ge=8, description="height of the strip at the bottom of the frame searched for seeds, rows")
    max_shift_px: float = Field(
        8.0, gt=0, description="how far the rails may move between consecutive frames near the camera, pixels"
    )
    max_gap_gauges: float = Field(
        1.5,
        gt=0,
        description="longest stretch without ridge a rail is followed across (an obstacle on the rail), "
        "in gauges at that row (at least 6 rows)",
    )


@dataclass(slots=True)
class _Measured:
    """One rail measured on consecutive rows: hits and the robust fit through them."""

    v: np.ndarray
    u_hit: np.ndarray
    found: np.ndarray
    fit: np.ndarray
    strength: np.ndarray
    measured: np.ndarray  # rows searched (near the camera only every few rows are)
    fitted: bool = False  # ``fit`` and ``found`` are the robust fit of these very hits

    def from_row(self, v_top: int) -> "_Measured":
        """The rows from ``v_top`` down."""
        i = max(int(v_top - self.v[0]), 0)
        return _Measured(
            self.v[i:], self.u_hit[i:], self.found[i:], self.fit[i:], self.strength[i:], self.measured[i:], self.fitted
        )

    def curve(self, top: int, bottom: int, reach: int = 3) -> RailCurve | None:
        """The fit from row index ``top`` to ``bottom``; across gaps in the hits (farther
        than ``reach`` rows from any hit) a straight line between the fit on either side:
        windows there see hits on one side only and would extrapolate them."""
        if bottom < top:
            return None
        c = np.zeros(len(self.found) + 1)
        self.found.cumsum(out=c[1:])
        idx = np.arange(len(self.found))
        near = (c.take(np.minimum(idx + reach + 1, len(idx))) - c.take(np.maximum(idx - reach, 0))) > 0
        u = np.where(near, self.fit, np.nan)[top : bottom + 1]
        ok = np.isfinite(u)
        if not count_true(ok):
            return None
        vv = self.v[top : bottom + 1]
        return RailCurve(int(vv[0]), interp(vv, vv[ok], u[ok]))


class RailTracker:
    """Finds the rails in one frame after another of a recording, keeping the last rails."""

    def __init__(self, params: RegionGrowingParams, gauge_m: float, hint: Rails | None):
        self.p = params
        self.gauge_m = gauge_m
        self.hint = hint
        self.previous: tuple[RailCurve, RailCurve] | None = None
        self.sign: float | None = None
        self._noise: dict[int, float] = {}  # ridge response sigma per scale, for this frame
        # Frames to wait before growing above the rails' top again, after a try that did not
        # get farther (the rails end there, or stay hidden): growing is the costly part.
        self._grow_wait = 0
        self._image: np.ndarray | None = None  # the frame being searched
        self._frames = 0
        # Starting afresh (seeds) is the costly step: while the rails stay lost (a tunnel, a
        # blank stretch) it is tried after 0, 1, 2, ... up to MAX_ACQUIRE_WAIT frames.
        self._failures = 0
        self._acquire_wait = 0

    # ------------------------------------------------------------------ per frame

    def find(self, image: np.ndarray) -> tuple[RailCurve, RailCurve] | None:
        result = None
        # The noise of the ridge response changes slowly: measured again every few frames.
        self._frames += 1
        if self._frames % NOISE_EVERY_FRAMES == 0 or self.previous is None:
            self._noise = {}
        self._image = image
        if self.previous is not None and self.sign is not None:
            grow = self._grow_wait <= 0
            self._grow_wait -= 1
            result = self._follow(image, *self.previous, self.sign, self.p.max_shift_px, grow=grow)
            if grow and result is not None:
                top_before = min(c.top for c in self.previous)
                if min(c.top for c in result) >= top_before - 2:
                    self._grow_wait = GROW_RETRY_FRAMES
        if result is None and self._acquire_wait > 0:
            self._acquire_wait -= 1  # lost for a while: starting afresh is tried less often
        elif result is None:
            result, sign = self._acquire(image)
            self.sign = sign if result is not None else self.sign
            self._failures = 0 if result is not None else self._failures + 1
            self._acquire_wait = min(self._failures - 1, MAX_ACQUIRE_WAIT) if result is None else 0
        self.previous = result
        if result is None:
            return None
        # The state keeps the whole rails: trimming them again every frame would shorten them
        # frame by frame.
        reported = self._reported(result)
        if any(c is None or len(c.u) < self.p.min_rows for c in reported):
            return None
        return reported

    def _reported(self, rails: tuple[RailCurve, RailCurve]) -> tuple[RailCurve | None, RailCurve | None]:
        """The rails as reported: each without the unsure rows at its end (``end_margin``)
        but for those confirmed on their own (:meth:`_confirmed_ends`); a rail hidden at its
        end (``derived_rows``) ends where the one it follows does."""
        ends = self._confirmed_ends(rails)
        if ends[0] is None and ends[1] is None:
            return None, None
        tops = [e.top if e is not None else ends[1 - k].top for k, e in enumerate(ends)]
        out = [(e if e is not None else rails[k]).below(tops[k]) for k, e in enumerate(ends)]
        if out[0] is None or out[1] is None:
            return out[0], out[1]
        # One rail confirmed farther than the other: the other follows it there, or it is
        # reported only half a gauge beyond the other (as in _finish).
        for k in range(2):
            seen, hidden = out[k], out[1 - k]
            if seen.top >= hidden.top:
                continue
            pair = continue_hidden_rail(seen, hidden, self.p.min_gauge_px)
            if pair is not None and pair[0] is not None:
                out[k], out[1 - k] = pair
            else:
                gauge = abs(float(seen.on_rows(hidden.top, hidden.top + 1)[0]) - hidden.u[0])
                out[k] = seen.below(max(seen.top, hidden.top - int(max(3.0, 0.5 * gauge))))
            break
        return out[0], out[1]

    def _confirmed_ends(self, rails: tuple[RailCurve, RailCurve]) -> list[RailCurve | None]:
        """Each rail as reported to its end (None for a rail hidden at its end), from a
        search without smoothing along the rail over its farthest rows. Smoothing along the
        rail is what finds faint far rails, but it smears the rail's end a few rows further
        (and the half-strength end falls a row or two short of where the rail stops), and it
        mixes a person just beyond or beside it into its last rows, pulling the curve there
        towards them; a row measured on its own is free of both. Far away (gauge at most
        CONFIRM_GAUGE_PX, where a row is many metres of track) and where the rail runs
        steeper than 45 degrees (on a flatter rail a small error across it is a large one
        along the row):

        * among the rows below the unsure ones (``end_margin``), one where the row on its own
          puts the rail well off the curve (more than 2 CONFIRM_PX, on a strong ridge) shows
          the curve pulled aside there: the rail is reported from below it;
        * the unsure rows, and up to EXTEND_ROWS rows beyond the curve's end, are measured
          against the line of the curve just below the unsure rows (what the smoothing did
          not pull), continued: those confirmed from below (a hit within CONFIRM_PX of the
          line on three rows in four) are reported after all, on that line.

        Both rails' rows are searched in one go (rows measured on their own do not mix)."""
        ends: list[RailCurve | None] = [None, None]
        checks = []
        # A rail hidden at its end is confirmed up to where it was seen (the caller derives
        # the rest from the other again, from the confirmed rows).
        whole, rails = rails, tuple(r.below(r.top + r.derived_rows) if r.derived_rows > 0 else r for r in rails)
        for k, rail in enumerate(rails):
            if rail is None:
                continue
            margin = min(rail.end_margin, len(rail.u) - 1)
            n = min(max(margin, CHECK_ROWS), len(rail.u) - 1)
            ends[k] = rail.below(rail.top + max(margin, 0))
            if n <= 0 or self._image is None or self.sign is None:
                continue
            # The sure part's own line, continued over the unsure rows and beyond the end.
            sure = ends[k] if margin > 0 and len(rail.u) - margin >= CHECK_ROWS else None
            extra = min(EXTEND_ROWS, rail.top) if sure is not None else 0
            v = np.arange(rail.top - extra, rail.top + n, dtype=np.float64)
            on_curve = rail.on_rows(rail.top - extra, rail.top + n)
            u = on_curve
            if sure is not None:
                u = on_curve.copy()
                u[: extra + margin] = sure.on_rows(rail.top - extra, rail.top + margin)
            gauge = np.abs(whole[1 - k].on_rows(rail.top - extra, rail.top + n) - u)
            slope = gradient(u) if len(v) > 1 else np.zeros(len(v))
            # Steep by the curve too (where a curve bends, the line and the curve part).
            steepest = np.maximum(np.abs(slope), np.abs(gradient(on_curve))) if sure is not None else np.abs(slope)
            usable = (gauge <= CONFIRM_GAUGE_PX) & (steepest <= 1.0)
            if count_true(usable):  # else nothing to confirm: the unsure rows are left out
                checks.append((k, margin, extra, v, u, gauge, slope, usable, steepest <= 1.0))
        if not checks:
            return ends
        cat = lambda i: np.concatenate([c[i] for c in checks])  # noqa: E731
        v, u, gauge, slope = cat(3), cat(4), cat(5), cat(6)
        hits = search_band(
            self._image, v, u, np.ones(len(v)), self._rail_width(gauge), self.sign, CONFIRM_SIGMA_FRACTION * self.p.threshold_sigma,
            noise=self._noise, ground_px=ground_reach(gauge), along=False, slope=slope,
        )  # fmt: skip
        start = 0
        for k, margin, extra, vk, uk, _, _, usable, steep_enough in checks:
            part = slice(start, start + len(vk))
            start += len(vk)
            found, strength = hits.found[part], hits.strength[part]
            off = np.abs(hits.u[part] - uk)
            rail = rails[k]
            unsure = extra + margin  # rows of vk beyond the sure part
            pulled = found & usable & (off > 2.0 * CONFIRM_PX) & (strength >= 2.0 * self.p.threshold_sigma)
            pulled[:unsure] = False
            if count_true(pulled):
                ends[k] = rail.below(int(vk[pulled.nonzero()[0][-1]]) + 1)
                continue
            if unsure <= 0:
                ends[k] = rail
                continue
            ok = (found & usable & (off <= CONFIRM_PX))[:unsure]
            # From the bottom of the unsure rows up: the farthest confirmed row such that at
            # least three in four rows from it down are confirmed, of those that can be (a
            # row too near to be checked is left to the rows around it; one too flat is not:
            # there the line may have left a curve).
            counted = (usable | ~steep_enough)[:unsure]
            checked = np.maximum(np.cumsum(counted[::-1])[::-1], 1)
            confirmed = np.cumsum(ok[::-1])[::-1]
            good = (ok & (confirmed >= 0.75 * checked) & (confirmed >= 3)).nonzero()[0]
            if good.size:
                first = int(good[0])
                ends[k] = RailCurve(int(vk[first]), np.concatenate([uk[first:unsure], rail.u[margin:]]), rail.end_margin)
        return ends

    def _acquire(self, image: np.ndarray) -> tuple[tuple[RailCurve, RailCurve] | None, float | None]:
        """Start afresh: from the calibration hint if there is one, else from seeds."""
        signs = sign_options(self.p.polarity)
        if self.sign is not None and self.sign in signs:  # the polarity seen last is the likeliest
            signs = (self.sign,) + tuple(s for s in signs if s != self.sign)
        candidates = []
        if self.hint is not None:
            h = image.shape[0]
            left = RailCurve.from_polyline(self.hint.left, 0, h - 1)
            right = RailCurve.from_polyline(self.hint.right, 0, h - 1)
            for sign in signs:
                got = self._follow(image, left, right, sign, 2.0 * self.p.max_shift_px, grow=False)
                if got is not None:
                    # Where the track leaves the hint (a curve the marks do not follow, a
                    # grade), its band loses the rails: grown on from where they were found.
                    grown = self._follow(image, got[0], got[1], sign, 3.0, look_above=False)
                    if grown is not None and self._quality(grown) > self._quality(got):
                        got = grown
                    candidates.append((self._quality(got), got, sign))
        h = image.shape[0]
        # Seeds in the bottom strip; if none grows into rails, in the strips above it (a
        # rail may leave the image sideways before the bottom), up to SEED_STRIPS of them.
        for k in range(SEED_STRIPS):
            if candidates:
                break
            bottom = h - k * self.p.seed_rows
            if bottom - self.p.seed_rows < h // 2:
                break
            for pair in find_seed_pairs(image, signs, self.p.seed_rows, bottom=bottom):
                top = bottom - self.p.seed_rows
                left = RailCurve.line(pair.left_u, pair.left_slope, pair.v_ref, top, bottom - 1)
                right = RailCurve.line(pair.right_u, pair.right_slope, pair.v_ref, top, bottom - 1)
                got = self._follow(image, left, right, pair.sign, 3.0, look_above=False)
                if got is not None:
                    candidates.append((self._quality(got), got, pair.sign))
        if not candidates:
            return None, None
        _, best, sign = max(candidates, key=lambda c: c[0])
        return best, sign

    @staticmethod
    def _quality(rails: tuple[RailCurve, RailCurve]) -> float:
        return float(len(rails[0].u) + len(rails[1].u))

    # ------------------------------------------------------------------ measuring

    def _rail_width(self, gauge_px: np.ndarray) -> np.ndarray:
        return np.maximum(gauge_px, 0.0) * (self.p.rail_width_m / self.gauge_m)

    def _measure_all(self, image, bands, sign, half: int | None = None) -> list[RidgeHits]:
        """The ridge hits of several rails' rows, ``bands`` of (v, u_pred, gauge, search),
        in one search (the same hits as one search per rail); ``half``: the bands' half
        width (default: wide enough for the widest ridge scale)."""
        bands = [Band(v, u, search, self._rail_width(g), ground_reach(g)) for v, u, g, search in bands]
        return search_bands(image, bands, sign, self.p.threshold_sigma, half=half, noise=self._noise)

    def _measure_rows(self, image, v, rows, preds, gauge, sign, search) -> list[RidgeHits]:
        """``_measure_all`` of each rail predicted on rows v (``preds``, u per row) on the
        selected rows, as hits on all rows v (nothing on the others)."""
        got = self._measure_all(image, [(v[rows], u[rows], gauge[rows], search[rows]) for u in preds], sign)
        # Rows skipped between measured ones: strength as on the nearest (interpolated).
        skipped = count_true(rows) < len(rows)
        if skipped:
            all_rows, measured = np.arange(len(v)), rows.nonzero()[0]
        out = []
        for g in got:
            u = np.full(len(v), np.nan)
            found = np.zeros(len(v), dtype=bool)
            u[rows], found[rows] = g.u, g.found
            if skipped:
                strength = interp(all_rows, measured, g.strength)
            else:
                strength = np.zeros(len(v))
                strength[rows] = g.strength
            out.append(RidgeHits(v, u, strength, found, rows))
        return out

    def _smooth(self, v, hits: list[RidgeHits], gauge) -> list[_Measured]:
        """The robust fit of each rail's hits on rows v (all fitted together)."""
        half = clip(0.5 * gauge, 3.0, 50.0)
        reject = clip(0.15 * gauge, 0.75, 3.0)
        u = np.stack([h.u for h in hits])
        fit, inliers = robust_smooth(v, u, np.stack([h.found for h in hits]), half, reject)
        return [
            _Measured(v, np.where(inliers[k], h.u, np.nan), inliers[k], fit[k], h.strength, h.measured_rows(), True)
            for k, h in enumerate(hits)
        ]

    def _max_gap(self, gauge: np.ndarray) -> np.ndarray:
        return np.maximum(6.0, self.p.max_gap_gauges * nan_to_zero(gauge))

    def _max_gap_at(self, gauge: float) -> float:
        """``_max_gap`` of one gauge, in Python floats (the same number: NaN counts as 0,
        an infinite gauge as the largest float, as np.nan_to_num makes them)."""
        gauge = 0.0 if math.isnan(gauge) else min(max(gauge, -sys.float_info.max), sys.float_info.max)
        return max(6.0, self.p.max_gap_gauges * gauge)

    def _follow(
        self, image, pred_l: RailCurve, pred_r: RailCurve, sign: float, max_shift: float,
        look_above: bool = True, grow: bool = True,
    ):
        """Both rails near a prediction: every row searched (after measuring the frame's shift
        on the near rows if the rails are off the prediction), robust fit, extent, then
        growing above the top. None if the rails are not there."""
        h, w = image.shape
        v_top = min(pred_l.top, pred_r.top)
        if look_above:
            # The rails may reach farther now than in the last frame (the camera shakes, the
            # train moves, a person steps aside): search a few rows above their top (the end
            # margin and then some), in every frame; if the ridge goes on to the top of
            # those, growing follows it. (Seeds are grown from their own top: a straight
            # line continued far up would leave a curve.)
            v_top = max(v_top - LOOK_ABOVE_ROWS, 0)
        v = np.arange(v_top, h, dtype=np.float64)
        ul, ur = pred_l.on_rows(v_top, h), pred_r.on_rows(v_top, h)
        gauge = ur - ul
        usable = (gauge >= self.p.min_gauge_px).nonzero()[0]
        if usable.size < self.p.min_rows // 2:
            return None
        first = usable[0]
        v, ul, ur, gauge = v[first:], ul[first:], ur[first:], gauge[first:]

        # Narrow band around the prediction, on every row far away; near the camera, where
        # the rails are wide, straight and tens of rows make a metre, on every 2nd or 4th
        # row (the fit's windows there span tens of rows anyway).
        rows = (gauge < 20) | ((v % 2 == 0) & (gauge < 40)) | ((v % 4 == 0) & (gauge < 80)) | (v % 8 == 0)
        if not look_above:  # a seed's few rows: every one of them
            rows[:] = True
        near = gauge >= 8.0
        hits = self._measure_rows(image, v, rows, (ul, ur), gauge, sign, clip(0.3 * gauge, 1.0, 4.0))
        if count_true(near) >= 8 and not all(self._on_target(hh, u, near & rows) for hh, u in zip(hits, (ul, ur))):
            # The frame moved more than the band allows: measure the shift with a wide search
            # on the near rows, then search again around the shifted prediction.
            shift_l, shift_r = self._shift(image, v, (ul, ur), gauge, near, sign, max_shift)
            ul, ur = ul + shift_l, ur + shift_r
            gauge = ur - ul
            hits = self._measure_rows(image, v, rows, (ul, ur), gauge, sign, clip(0.3 * gauge, 1.0, 4.0))
        hits = self._recentre_thin(image, v, rows, (ul, ur), gauge, sign, hits)
        left, right = self._smooth(v, hits, gauge)
        if count_true(left.found) < self.p.min_rows // 2 or count_true(right.found) < self.p.min_rows // 2:
            return None
        if grow:
            left, right = self._grow(image, left, right, sign, None if not look_above else LOOK_ABOVE_ROWS // 2)
        if grow or (look_above and (_found_above(left, pred_l.top) or _found_above(right, pred_r.top))):
            # Grown rows, and those found above the last frame's top, followed an
            # extrapolation: search them again around the fit. (Below, the band follows the
            # last frame's fit, which was refined.)
            left, right = self._refine_top(image, left, right, sign)
        return self._finish(left, right)

    def _refine_top(self, image, left: _Measured, right: _Measured, sign: float) -> tuple[_Measured, _Measured]:
        """Search the top rows of each rail again, in a band centred on the fit through all
        its hits. There the band followed an extrapolation (growing) or the last frame's
        rails (following): if that was off, the band was not straight along the rail, and
        smoothing along a band that ends there pulls the hits towards the prediction."""
        fits = [m.fit for m in (left, right)]  # nothing grown: the fit of the search holds
        again = [k for k, m in enumerate((left, right)) if not np.isfinite(m.fit).all()]
        if len(again) == 2 and len(left.v) == len(right.v) and left.v[0] == right.v[0]:  # on the same rows: together
            fit, _ = robust_smooth(left.v, np.stack([left.u_hit, right.u_hit]), np.stack([left.found, right.found]), np.full(len(left.v), 6.0), 1.5)
            fits = [_fill(fit[0]), _fill(fit[1])]
        else:
            for k in again:
                m = (left, right)[k]
                fits[k] = _fill(robust_smooth(m.v, m.u_hit, m.found, np.full(len(m.v), 6.0), 1.5)[0])
        searches = []  # (rail, its rows searched again), and the bands
        bands = []
        for k, m in enumerate((left, right)):
            top = self._hit_top(m)
            if top is None:
                continue
            other = (left, right)[1 - k]
            rows = ((m.v >= top - 2) & (m.v <= top + REFINE_ROWS)).nonzero()[0]
            if rows.size < 4:
                continue
            v = m.v[rows]
            u_pred = fits[k][rows]
            u_other = interp(v, other.v, fits[1 - k])
            gauge = np.abs(u_other - u_pred)
            searches.append((k, rows))
            bands.append((v, u_pred, gauge, clip(0.2 * gauge, 1.0, 2.0)))
        out = [left, right]
        for (k, rows), hits in zip(searches, self._measure_all(image, bands, sign) if bands else []):
            m = out[k]
            u_hit, found, strength, measured = m.u_hit.copy(), m.found.copy(), m.strength.copy(), m.measured.copy()
            u_hit[rows], found[rows], strength[rows], measured[rows] = hits.u, hits.found, hits.strength, True
            out[k] = _Measured(m.v, u_hit, found, m.fit, strength, measured)
        return out[0], out[1]

    def _recentre_thin(self, image, v, rows, preds, gauge, sign, hits: list[RidgeHits]) -> list[RidgeHits]:
        """The far rows searched again, in a band moved onto the rail by what the near rows
        show, where the frame moved since the last one.

        The sub-pixel centre of a thin rail (the smallest ridge scale: a peak barely wider
        than a sample) is pulled towards the nearest sample of the band by up to 0.15 px (the
        parabola through three samples of a narrow peak). The band's samples sit on the
        prediction, the last frame's rails; where the camera pitched or turned since, a
        straight rail is off it by the same amount on every row, so every far row is pulled
        the same way, and smoothing along the rail cannot average it out: the far gauge is
        then off by a few per cent (both rails pulled towards, or away from, each other).
        The near rows, wide rails on a smooth wide peak, are not: their offset from the
        prediction (a line in v per rail, exact for a small rotation of the camera over
        straight track) moves the far rows' band onto the rail, where the pull is nil."""
        thin = rows & (scale_index(self._rail_width(gauge)) == 0)
        if not thin.any():
            return hits
        # The far hits' own offset from the prediction: where the rails moved, the far hits
        # moved the same way, less (pulled back towards the samples); where they barely
        # moved, there is nothing to do (the cheap test that spares most still frames).
        far = []
        for h, u in zip(hits, preds):
            found_thin = thin & h.found
            far.append(float(median(h.u[found_thin] - u[found_thin])) if count_true(found_thin) else 0.0)
        if max(abs(f) for f in far) < 0.5 * RECENTRE_MIN_PX:
            return hits
        near = rows & ~thin & (gauge <= RECENTRE_NEAR_GAUGES * gauge[thin].max())
        moved = []
        for h, u, far_offset in zip(hits, preds, far):
            ok = near & h.found
            line = robust_line(v[ok], h.u[ok] - u[ok], min_points=RECENTRE_MIN_ROWS) if ok.sum() >= RECENTRE_MIN_ROWS else None
            move = None if line is None else line[0] + line[1] * v[thin]
            seen = h.found[thin]
            if move is not None and seen.any():
                # Else the far rails moved otherwise than the near ones (a curve, the train
                # moving on along it), and the line does not tell where they are.
                expected = float(median(move[seen]))
                same_way = far_offset * expected >= 0.0 and abs(far_offset) <= RECENTRE_RATIO_MAX * abs(expected)
                move = move if same_way else None
            moved.append(move)
        if all(m is None or np.abs(m).max() < RECENTRE_MIN_PX for m in moved):
            return hits
        shifted = [u[thin] + (0.0 if m is None else m) for u, m in zip(preds, moved)]
        # Only the rail's centre is measured again, on the rows it was found on: a pixel
        # either side of the moved band's centre, kept where it lies within half a pixel of
        # the first hit (beside a person the moved band may reach the person's flank).
        again = self._measure_all(image, [(v[thin], u, gauge[thin], np.ones(int(thin.sum()))) for u in shifted], sign, half=THIN_HALF)
        out = []
        for h, a in zip(hits, again):
            first = h.u[thin]
            with np.errstate(invalid="ignore"):
                keep = h.found[thin] & a.found & (np.abs(a.u - first) <= RECENTRE_AGREE_PX)
            u = h.u.copy()
            u[thin] = np.where(keep, a.u, first)
            out.append(RidgeHits(h.v, u, h.strength, h.found, h.measured))
        return out

    @staticmethod
    def _on_target(hits: RidgeHits, u_pred: np.ndarray, near: np.ndarray) -> bool:
        """Whether a search found the rail on most of the (measured) near rows, centred in
        its band."""
        ok = near & hits.found
        if count_true(ok) < 0.3 * max(count_true(near), 1):
            return False
        return abs(float(median(hits.u[ok] - u_pred[ok]))) < 0.75

    def _shift(self, image, v, preds, gauge, rows, sign, max_shift) -> list[np.ndarray]:
        """Each prediction's error on every row (``preds``: u per row of each rail), as a line
        in v fitted to the near rows' hits."""
        vv, gg = v[rows][::3], gauge[rows][::3]
        search = clip(0.4 * gg, 2.0, max_shift)
        uus = [u[rows][::3] for u in preds]
        out = []
        for uu, hits in zip(uus, self._measure_all(image, [(vv, uu, gg, search) for uu in uus], sign)):
            fit = robust_line(vv[hits.found], (hits.u - uu)[hits.found], min_points=6)
            out.append(np.zeros_like(v) if fit is None else fit[0] + fit[1] * v)
        return out

    # ------------------------------------------------------------------ growing upwards

    def _grow(
        self, image, left: _Measured, right: _Measured, sign: float, start_within: int | None = None
    ) -> tuple[_Measured, _Measured]:
        """Extend both rails upwards from the top of the searched rows, chunk by chunk, while
        each keeps finding its ridge. With ``start_within`` (following), a rail whose hits
        end farther than that below the searched top grows from its top hit. The rails grow
        in step: one more than a chunk ahead waits for the other, whose curve gives the gauge."""
        rails = [left, right]
        active = [True, True]
        chunk = 0  # rows grown per pass; the curves use the top max(16, 3 * chunk) hits
        if start_within is not None:
            # A rail whose hits end below the searched rows was searched there along the
            # last frame's rails continued straight (a curve turns away from them): it grows
            # on from its own top hits instead. (Growing only the rail that ends short of the
            # other, cheaper, left the curved scenario's worst row 1.1 px off.)
            for k, r in enumerate(rails):
                top = self._hit_top(r)
                if top is not None and top - r.v[0] > start_within:
                    rails[k] = r.from_row(int(top) - 1)
        # A rail that did not grow in a pass (it waits for the other, or has ended) keeps its
        # top and its curve: computed again only for a rail that changed.
        known: list[tuple] = [(None, None), (None, None)]  # per rail: (rail, its top hit)
        curve_of: list[tuple] = [(None, 0, None), (None, 0, None)]  # per rail: (rail, count, curve)
        for _ in range(200):  # bounded: each pass moves up at least 2 rows
            if not any(active):
                break
            for k, r in enumerate(rails):
                if known[k][0] is not r:
                    known[k] = (r, self._hit_top(r))
            tops = [known[0][1], known[1][1]]
            if None in tops:
                break
            # Cheap test first: a rail that ended well below the searched rows is done.
            g = abs(float(_first_finite(rails[1].fit) - _first_finite(rails[0].fit)))
            for k, r in enumerate(rails):
                if active[k] and tops[k] - r.v[0] > self._max_gap_at(g) + 2:
                    active[k] = False
            if not any(active):
                break
            # Each rail's curve through its top hits, once per pass (the costly part).
            count = max(16, 3 * chunk)
            for k, r in enumerate(rails):
                if curve_of[k][0] is not r or curve_of[k][1] != count:
                    curve_of[k] = (r, count, self._top_curve(r, count=count))
            curves = [curve_of[0][2], curve_of[1][2]]
            if any(c is None for c in curves):
                break
            v_top = max(tops)
            gauge_top = polyval_at(curves[1], v_top) - polyval_at(curves[0], v_top)
            if gauge_top < self.p.min_gauge_px:
                break
            chunk = min(max(round(0.3 * gauge_top), 2), 16)
            searched = [int(r.v[0]) for r in rails]
            planned = []  # (rail index, searched top, its chunk's band): both searched in one go
            for k, r in enumerate(rails):
                if not active[k]:
                    continue
                searched_top = int(r.v[0])
                hit_top = int(tops[k])
                if active[1 - k] and searched_top < searched[1 - k] - chunk:
                    continue  # the other rail, behind, first: its curve up here would be a guess
                max_gap = self._max_gap_at(gauge_top)
                gap = hit_top - searched_top
                if searched_top <= 0 or gap > max_gap:
                    active[k] = False
                    continue
                band = None
                if gap >= chunk:
                    # A chunk or more above the top hit without ridge (the end of the rails, or
                    # something on them): the rest of the longest gap searched at once. Where
                    # nothing is there either, the rail ends as it would chunk by chunk (most
                    # growing ends this way); else it grows on chunk by chunk from here.
                    band = self._chunk_band(image, curves[k], curves[1 - k], searched_top, int(max_gap) + 1 - gap)
                    if band is not None:
                        band = (band, True)
                if band is None:
                    band = self._chunk_band(image, curves[k], curves[1 - k], searched_top, chunk)
                    band = None if band is None else (band, False)
                if band is None:
                    active[k] = False
                    continue
                planned.append((k, searched_top, band))
            for _ in range(2):  # the gaps searched at once, then chunks where the ridge came back
                again = []
                bands = [p[2][0] for p in planned]
                for (k, searched_top, (band, whole_gap)), hits in zip(planned, self._measure_all(image, bands, sign)):
                    grown = self._grown(rails[k], band, hits, searched_top)
                    if not count_true(grown.found[: searched_top - int(grown.v[0])]):
                        # Nothing found in the chunk: the top hit and the curve through the top
                        # hits are those of the rail before it (the same hits), not computed again.
                        known[k] = (grown, known[k][1])
                        curve_of[k] = (grown, curve_of[k][1], curve_of[k][2])
                    elif whole_gap:
                        chunk_band = self._chunk_band(image, curves[k], curves[1 - k], searched_top, chunk)
                        if chunk_band is None:
                            active[k] = False
                        else:
                            again.append((k, searched_top, (chunk_band, False)))
                        continue
                    rails[k] = grown
                if not again:
                    break
                planned = again
        return rails[0], rails[1]

    @staticmethod
    def _hit_top(r: _Measured) -> float | None:
        """Row of the topmost hit that is not isolated noise."""
        idx = r.found.nonzero()[0]
        if not idx.size:
            return None
        top = trim_sparse_top(r.found, int(idx[0]), measured=r.measured)
        return float(r.v[top]) if top < len(r.v) else None

    def _top_curve(self, r: _Measured, count: int = 16) -> np.ndarray | None:
        """Polynomial u(v) through the rail's topmost hits, to extrapolate upwards: a
        parabola when the hits span enough rows (curves bend fast far away), else a line."""
        idx = r.found.nonzero()[0][:count]
        if idx.size < 3:
            return None
        vv, uu = r.v[idx], r.u_hit[idx]
        line = robust_line(vv, uu, min_points=3)
        if line is None:
            return None
        if idx.size >= 12 and vv[-1] - vv[0] >= 12:  # np.ptp: the rows are ascending
            resid = np.abs(uu - (line[0] + line[1] * vv))
            keep = resid <= max(3.0 * 1.4826 * median(resid), 1.0)
            if count_true(keep) >= 10:
                return polyfit(vv[keep] - vv[0], uu[keep], 2) @ _shift_matrix(vv[0])
        return np.array([0.0, line[1], line[0]])

    def _chunk_band(self, image, curve, other_curve, searched_top: int, chunk: int):
        """The band (v, u_pred, gauge, search) of ``chunk`` rows above ``searched_top`` along
        the rail's top curve (and the other rail's, for the gauge); a few known rows below go
        along so that the smoothing along the rail has context. None where the rail is not
        followed there."""
        new_top = max(searched_top - chunk, 0)
        context = 6
        v = np.arange(new_top, searched_top + context, dtype=np.float64)
        u_pred = polyval(curve, v)
        du_dv = curve[:-1] * np.arange(len(curve) - 1, 0, -1)  # np.polyder(curve)
        if abs(polyval_at(du_dv, new_top)) > MAX_SLOPE:
            return None  # the rail turns too flat to be followed row by row
        gauge = np.abs(polyval(other_curve, v) - u_pred)
        if gauge[0] < self.p.min_gauge_px or u_pred[0] < 0 or u_pred[0] > image.shape[1] - 1:
            return None
        return v, u_pred, gauge, clip(0.35 * gauge, 1.0, 4.0)

    def _grown(self, r: _Measured, band, hits: RidgeHits, searched_top: int) -> _Measured:
        """The rail with the new rows of its chunk's search (``band``, ``hits``) on top."""
        v, gauge = band[0], band[2]
        n_new = searched_top - int(v[0])
        keep = slice(0, n_new)
        found = hits.found[keep] & (gauge[keep] >= self.p.min_gauge_px)
        return _Measured(
            np.concatenate([v[keep], r.v]),
            np.concatenate([np.where(found, hits.u[keep], np.nan), r.u_hit]),
            np.concatenate([found, r.found]),
            np.concatenate([np.full(n_new, np.nan), r.fit]),
            np.concatenate([hits.strength[keep], r.strength]),
            np.concatenate([np.ones(n_new, dtype=bool), r.measured]),
        )

    # ------------------------------------------------------------------ result

    def _finish(self, left: _Measured, right: _Measured) -> tuple[RailCurve, RailCurve] | None:
        """Final robust fit of each rail over all rows, and the rows where it really is."""
        # Both rails on a common row grid (the grown parts may differ in height).
        v0 = int(min(left.v[0], right.v[0]))
        v1 = int(max(left.v[-1], right.v[-1]))
        v = np.arange(v0, v1 + 1, dtype=np.float64)
        ul, fl, sl, gl, ml = _on_rows(left, v)
        ur, fr, sr, gr, mr = _on_rows(right, v)
        # Gauge on every row from the first fit of each rail (straight across its gaps, and
        # on from the top hit on grown rows).
        gauge = _fill(np.where(np.isfinite(gr), gr, ur)) - _fill(np.where(np.isfinite(gl), gl, ul))
        if not count_true(np.isfinite(gauge)):
            return None
        gauge = np.where(np.isfinite(gauge), gauge, 0.0)
        out, strong = [], []
        rails = ((left, ul, fl, sl, ml), (right, ur, fr, sr, mr))
        # A rail grown or searched again since its fit is fitted again (both together).
        again = [k for k, (rail, *_) in enumerate(rails) if not (rail.fitted and len(rail.v) == len(v))]
        smoothed = {}
        if again:
            hits = [RidgeHits(v, u, s, f & (gauge >= self.p.min_gauge_px), m) for _, u, f, s, m in (rails[k] for k in again)]
            smoothed = dict(zip(again, self._smooth(v, hits, np.maximum(gauge, self.p.min_gauge_px))))
        for k, (rail, u, f, strength, measured) in enumerate(rails):
            m = smoothed.get(k, rail)
            top = extent_from_bottom(m.found, self._max_gap(gauge))
            top = trim_sparse_top(m.found, top, measured=measured)
            top = sharpen_end(m.found, strength, top)
            # Where a curve turns the rail flatter than MAX_SLOPE px per row, one row no
            # longer pins down u: the rail is reported up to there.
            hit_rows = m.found.nonzero()[0]
            if top >= len(v) or hit_rows.size == 0:
                return None
            bottom = int(hit_rows[-1])
            slope = np.abs(gradient(_fill(m.fit[top : bottom + 1]))) if bottom > top else np.zeros(1)
            steep = (slope > MAX_SLOPE).nonzero()[0]
            if steep.size:
                top = int(top + steep[-1] + 1)
            if bottom - top + 1 < self.p.min_rows:
                return None
            curve = m.curve(top, bottom)
            if curve is None:
                return None
            # Faint at its end (night, fog), a rail's last rows are measured less surely.
            end = strength[top : top + 12][m.found[top : top + 12]]
            faint = end.size == 0 or float(median(end)) < 2.0 * self.p.threshold_sigma
            curve.end_margin = END_MARGIN_ROWS * (2 if faint else 1)
            out.append(curve)
            strong.append(m.found & (strength >= 2.0 * self.p.threshold_sigma))
        left_c, right_c = out
        # One rail seen beyond the other's end (the other hidden behind a person or a post,
        # or too faint): the hidden one follows it towards their common vanishing point, as
        # far as the gauge this gives keeps shrinking. Where that does not hold, one rail
        # alone is believed only half a gauge beyond the other's end: with nothing to check
        # its gauge against, a faint far rail may have wandered onto another edge.
        for k in range(2):
            mine, other = out[k], out[1 - k]
            g_top = float(gauge[int(other.top - v0)])
            limit = other.top - int(max(3.0, 0.5 * g_top))
            if mine.top >= limit:
                continue
            pair = continue_hidden_rail(mine, other, self.p.min_gauge_px)
            if pair is not None:
                pair = _while_strong(pair, strong[k], v0, other.top)
            if pair is not None:
                out[k], out[1 - k] = pair
                out[1 - k].end_margin = out[k].end_margin
                continue
            out[k] = mine.below(limit)
            if out[k] is None or len(out[k].u) < self.p.min_rows:
                return None
        for k in range(2):
            # A rail that ends at something far brighter or darker than itself (a person on
            # it) was smoothed together with it over its last rows: report less of them.
            if obstacle_above(self._image, out[k]):
                out[k].end_margin += 2 * END_MARGIN_ROWS
        left_c, right_c = out
        # The left rail must stay left of the right one wherever both are known.
        lo, hi = max(left_c.top, right_c.top), min(left_c.bottom, right_c.bottom)
        if hi - lo + 1 < self.p.min_rows:
            return None
        vv = np.arange(lo, hi + 1, dtype=np.float64)
        ul, ur = left_c.on_rows(lo, hi + 1), right_c.on_rows(lo, hi + 1)
        if count_true(ur - ul <= 0):
            return None
        cut = gauge_break(vv, ul, ur)
        if cut is not None:
            left_c, right_c = left_c.below(cut), right_c.below(cut)
            if left_c is None or right_c is None or min(left_c.bottom, right_c.bottom) - cut + 1 < self.p.min_rows:
                return None
        if not reaches_towards_vanishing_point(left_c, right_c):
            return None
        return left_c, right_c


def _while_strong(pair, strong: np.ndarray, v0: int, alone_below: int, window: int = 6):
    """(seen, hidden) of ``continue_hidden_rail`` cut to the rows where the seen rail, alone
    above row ``alone_below``, is strong (``strong``: per row from ``v0``, a hit at least
    twice the threshold) on at least half of every ``window`` rows: a faint rail alone may
    have wandered onto another edge. None when nothing is left."""
    seen, hidden = pair
    if seen is None:
        return None
    lo, hi = seen.top - v0, alone_below - v0
    if hi <= lo:
        return pair
    c = np.zeros(len(strong) + 1)
    strong.cumsum(out=c[1:])
    idx = np.arange(lo, hi)
    dense = (c.take(np.minimum(idx + window, len(strong))) - c[lo:hi]) >= 0.5 * window  # c[lo:hi]: c[idx]
    weak = (~dense).nonzero()[0]
    if not weak.size:
        return pair
    top = v0 + int(idx[weak[-1]]) + 1
    if top >= alone_below:
        return None
    return seen.below(top), hidden.below(top)


def _found_above(m: _Measured, top: int) -> bool:
    """Whether the search found the rail on more than END_MARGIN_ROWS rows above ``top``:
    farther than the smear of the last frame's end (the rail reaches farther now)."""
    above = m.v < top
    return int(count_true(m.found[above])) > END_MARGIN_ROWS


def _shift_matrix(v0: float) -> np.ndarray:
    """Turns coefficients of a parabola in (v - v0) into coefficients in v (np.polyval order)."""
    return np.array([[1.0, -2.0 * v0, v0 * v0], [0.0, 1.0, -v0], [0.0, 0.0, 1.0]])


def _on_rows(m: _Measured, v: np.ndarray) -> tuple[np.ndarray, ...]:
    """A rail's hits, hit mask, strengths, first fit and searched rows on the rows v (a
    superset of its own)."""
    if len(m.v) == len(v) and m.v[0] == v[0]:  # its own rows: its own arrays (read, never written)
        return m.u_hit, m.found, m.strength, m.fit, m.measured
    u = np.full(len(v), np.nan)
    f = np.zeros(len(v), dtype=bool)
    strength = np.zeros(len(v))
    fit = np.full(len(v), np.nan)
    idx = (m.v - v[0]).astype(np.int64)
    u[idx] = m.u_hit
    f[idx] = m.found
    strength[idx] = m.strength
    fit[idx] = m.fit
    measured = np.zeros(len(v), dtype=bool)
    measured[idx] = m.measured
    return u, f, strength, fit, measured


def _first_finite(u: np.ndarray) -> float:
    """``_fill(u)[0]``: the first finite value (NaN when there is none)."""
    ok = np.isfinite(u).nonzero()[0]
    return float(u[ok[0]]) if ok.size else float("nan")


def _fill(u: np.ndarray) -> np.ndarray:
    ok = np.isfinite(u)
    if not count_true(ok):
        return u
    idx = np.arange(len(u))
    return interp(idx, idx[ok], u[ok])


class RegionGrowingFinder:
    """The `region-growing` stage: one per recording (it keeps the last frame's rails)."""

    def __init__(self, params: RegionGrowingParams):
        self.params = params
        self._marks = load_rail_marks(params.calibration) if params.calibration is not None else None
        self.gauge_m = self._marks.gauge_m if self._marks is not None else params.gauge_m
        self._ground = GroundMap.from_marks(self._marks) if self._marks is not None else None
        self._tracker: RailTracker | None = None

    def find(self, frame: Frame) -> Rails | None:
        image = working_image(frame)
        if self._tracker is None:
            hint = None
            if self._marks is not None:
                check_image_size(self._marks, frame.width, frame.height, self.params.calibration, "region-growing")
                hint = rails_from_marks(self._marks, frame.height)
            self._tracker = RailTracker(self.params, self.gauge_m, hint)
        found = self._tracker.find(image)
        if found is None:
            return None
        left, right = found
        top = max(left.top, right.top)
        bottom = min(left.bottom, right.bottom)
        both_measured = max(left.top + left.derived_rows, right.top + right.derived_rows)
        v = np.arange(top, bottom + 1, dtype=np.float64)
        # Rows both curves hold: their own u there (what .at gives on them).
        ul, ur = left.u[top - left.top : bottom + 1 - left.top], right.u[top - right.top : bottom + 1 - right.top]
        return rails_with_extrapolation(v, ul, ur, self.params, self.gauge_m, self._ground, gauge_top=both_measured)
