"""Whether found rails are believable: checks the finders apply to a pair of rail curves."""

from __future__ import annotations

import numpy as np

from fuzzyh_batch.rails.curve import RailCurve


def reaches_towards_vanishing_point(left: RailCurve, right: RailCurve, fraction: float = 0.25) -> bool:
    """Whether two curves look like the rails of one track: going up the image they converge
    (the lines through their near 30 rows meet above), and they are found over at least
    ``fraction`` of the rows between their common bottom and that meeting row (rails run
    far into the distance; two short lines in clutter do not)."""
    lo, hi = max(left.top, right.top), min(left.bottom, right.bottom)
    v = np.arange(max(lo, hi - 30), hi + 1, dtype=np.float64)
    if len(v) < 2:
        return False
    bl, al = np.polyfit(v, left.at(v), 1)
    br, ar = np.polyfit(v, right.at(v), 1)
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
    ground = float(np.median(below))
    on_rail = image[np.arange(top, top + rows), np.rint(rail.u[:rows]).astype(np.int64)]
    contrast = max(float(np.median(np.abs(on_rail - ground))), float(np.std(below)))
    above = image[top - rows : top, u - half_width : u + half_width + 1]
    return float(np.max(np.abs(above - ground))) > 3.0 * contrast


def gauge_break(v: np.ndarray, ul: np.ndarray, ur: np.ndarray, reliable_px: float = 12.0) -> int | None:
    """The row below which the far rails stop agreeing with the near ones, or None.

    Across the track (on the rails' normal) the gauge in pixels shrinks smoothly with
    distance: a parabola in v fitted where it is wide continues it. Far away, where a faint
    rail may have been pulled onto a neighbouring edge, a gauge more than 20 % (and 1.5 px)
    off that trend means the rails are no longer both right: they end below it."""
    slope = 0.5 * (np.gradient(ul) + np.gradient(ur)) if len(v) > 1 else np.zeros(len(v))
    gauge = (ur - ul) / np.sqrt(1.0 + slope * slope)
    reliable = gauge >= reliable_px
    if reliable.sum() < 20 or reliable.all():
        return None
    trend = np.polyval(np.polyfit(v[reliable] - v[0], gauge[reliable], 2), v - v[0])
    bad = ~reliable & (np.abs(gauge - trend) > np.maximum(1.5, 0.2 * trend))
    if not bad.any():
        return None
    return int(v[np.flatnonzero(bad)[-1]] + 1)
