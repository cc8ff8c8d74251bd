"""Whether found rails are believable: checks the finders apply to a pair of rail curves."""

from __future__ import annotations

import numpy as np

from fuzzyh_batch.rails.curve import RailCurve
from fuzzyh_batch.rails.fit import clip, count_true, gradient, median, polyfit_each, robust_smooth, std


def reaches_towards_vanishing_point(left: RailCurve, right: RailCurve, fraction: float = 0.25) -> bool:
    """Whether two curves look like the rails of one track: going up the image they converge
    (the lines through their near 30 rows meet above), and they are found over at least
    ``fraction`` of the rows between their common bottom and that meeting row (rails run
    far into the distance; two short lines in clutter do not)."""
    lo, hi = max(left.top, right.top), min(left.bottom, right.bottom)
    first = max(lo, hi - 30)
    v = np.arange(first, hi + 1, dtype=np.float64)
    if len(v) < 2:
        return False
    (bl, al), (br, ar) = polyfit_each(v, (left.on_rows(first, hi + 1), right.on_rows(first, hi + 1)), 1)
    if br - bl <= 1e-6:  # not converging going up
        return False
    v_meet = hi - ((ar + br * hi) - (al + bl * hi)) / (br - bl)
    return hi - lo >= fraction * (hi - v_meet)


def obstacle_above(image: np.ndarray, rail: RailCurve, rows: int = 8, half_width: int = 4) -> bool:
    """Whether just above a rail's end, around where it would go on, the image holds
    something much brighter or darker than the rail is against its ground."""
    h, w = image.shape
    top, u = rail.top, int(round(float(rail.u[0])))
    if top - rows < 0 or not (half_width + 6 <= u < w - half_width - 6) or len(rail.u) < rows:
        return False
    below = image[top : top + rows, u - half_width - 6 : u + half_width + 7]
    ground = float(median(below))
    above = image[top - rows : top, u - half_width : u + half_width + 1]
    peak = float(np.maximum.reduce(np.abs(above - ground), axis=None))  # np.max, without its dispatch
    spread = float(std(below))
    if peak <= 3.0 * spread:  # the contrast is at least the spread: no need to measure the rail's
        return False
    on_rail = image[np.arange(top, top + rows), np.rint(rail.u[:rows]).astype(np.int64)]
    contrast = max(float(median(np.abs(on_rail - ground))), spread)
    return peak > 3.0 * contrast


def gauge_break(v: np.ndarray, ul: np.ndarray, ur: np.ndarray, reliable_px: float = 12.0) -> int | None:
    """The row below which the far rails stop agreeing with each other, or None.

    Across the track (on the rails' normal) the gauge in pixels goes as 1 / distance, and
    distance grows up the image on any visible track: going up, the gauge keeps shrinking,
    and smoothly (a gradient or a curve changes how fast, never in a step). Far away, where
    the gauge is under ``reliable_px``, a faint rail pulled onto a neighbouring edge breaks
    that: the gauge grows going up (by more than 0.3 px or 5 %), or steps away from its
    own smooth course (a local fit over a gauge's worth of rows) by more than 20 % (and
    1.5 px). Both rails end below the lowest such row."""
    slope = 0.5 * (gradient(ul) + gradient(ur)) if len(v) > 1 else np.zeros(len(v))
    gauge = (ur - ul) / np.sqrt(1.0 + slope * slope)
    reliable = gauge >= reliable_px
    n_reliable = count_true(reliable)
    if n_reliable < 20 or n_reliable == len(reliable):
        return None
    # Going up (towards index 0): the least gauge seen below each row.
    below = np.minimum.accumulate(gauge[::-1])[::-1]
    below = np.concatenate([below[1:], [gauge[-1]]])
    grows = gauge > below + np.maximum(0.3, 0.05 * below)
    fit, _ = robust_smooth(v, gauge, np.ones(len(v), dtype=bool), clip(gauge, 3.0, 50.0), np.maximum(1.5, 0.2 * gauge))
    steps = np.abs(gauge - fit) > np.maximum(1.5, 0.2 * fit)
    bad = ~reliable & (grows | steps)
    if not count_true(bad):
        return None
    return int(v[bad.nonzero()[0][-1]] + 1)


END_ROWS = 3  # a rail's farthest rows left out where its course is measured


def continue_hidden_rail(
    seen: RailCurve,
    hidden: RailCurve,
    min_gauge_px: float,
    fit_rows: int = 12,
    max_slope: float = 1.5,
    max_ratio_error_px: float = 0.25,
) -> tuple[RailCurve, RailCurve] | None:
    """Where one rail is seen beyond the other's end (the other hidden behind a person or a
    post, or too faint), the hidden one on those rows, and how far the seen one is believed.

    On straight track the rails of each side, seen from the camera, lie in vertical planes:
    in the image they run towards one vanishing point whatever the gradient, each at a fixed
    ratio of distances from it, ``(u_r - u_vp) = rho (u_l - u_vp)``. The point and the ratio
    come from the lines of both rails over ``fit_rows`` common rows near the hidden one's end; the
    hidden rail follows the seen one by that ratio (on curves, approximately: the point
    drifts as the track turns). The seen rail is believed up to where the gauge this gives
    stops shrinking upwards (visible track always narrows with distance), falls below
    ``min_gauge_px``, or the seen rail turns flatter than ``max_slope`` px per row (a curve
    seen from low down: there the point drifts fast); and not at all where the ratio misses
    the hidden rail by more than ``max_ratio_error_px`` on the rows below its end. Returns
    (seen, hidden), both up to that row, or None when the rails do not converge to a point
    above or the ratio does not hold (then the caller keeps its own rule)."""
    top = hidden.top
    if seen.top >= top:
        return None
    # The hidden rail's last few rows are its least sure (a person stands there): the lines
    # are fitted below them.
    first = top + END_ROWS
    stop = min(first + fit_rows, seen.bottom, hidden.bottom) + 1
    v = np.arange(first, stop, dtype=np.float64)
    if len(v) < 4:
        return None
    (bs, as_), (bh, ah) = polyfit_each(v, (seen.on_rows(first, stop), hidden.on_rows(first, stop)), 1)
    if abs(bs - bh) < 1e-6:
        return None
    v_vp = (ah - as_) / (bs - bh)
    if not v_vp < top:  # the lines must meet above (on a rising gradient the rails go on above that point)
        return None
    u_vp = as_ + bs * v_vp
    us, uh = as_ + bs * top, ah + bh * top
    if abs(us - u_vp) < 1e-6:
        return None
    rho = (uh - u_vp) / (us - u_vp)
    # The ratio must hold where both rails are known (three times the fitted rows): lens
    # distortion or a curve bends it, and then it does not carry the hidden rail either.
    stop = min(first + 3 * fit_rows, seen.bottom, hidden.bottom) + 1
    if np.maximum.reduce(np.abs(u_vp + rho * (seen.on_rows(first, stop) - u_vp) - hidden.on_rows(first, stop))) > max_ratio_error_px:
        return None
    rows = np.arange(seen.top, top, dtype=np.float64)  # the rows the seen rail has alone
    u_seen = seen.on_rows(seen.top, top)
    u_hidden = u_vp + rho * (u_seen - u_vp)
    gauge = np.abs(u_hidden - u_seen)
    # Going up from the hidden rail's end: the gauge must keep shrinking (a little noise
    # aside) and stay wide enough to tell the rails apart.
    below = np.minimum.accumulate(np.concatenate([[abs(uh - us)], gauge[::-1]]))[:-1][::-1]
    steep = np.abs(gradient(u_seen)) > max_slope if len(rows) > 1 else np.zeros(len(rows), dtype=bool)
    bad = (gauge < min_gauge_px) | (gauge > below + np.maximum(0.3, 0.05 * below)) | steep
    bad_rows = bad.nonzero()[0]
    first_ok = int(bad_rows[-1]) + 1 if bad_rows.size else 0
    if first_ok >= len(rows):
        return seen.below(top), hidden
    new_top = int(rows[first_ok])
    derived = top - new_top + hidden.derived_rows
    extended = RailCurve(new_top, np.concatenate([u_hidden[first_ok:], hidden.u]), hidden.end_margin, derived)
    return seen.below(new_top), extended
