"""Smooth curves through per-row rail hits, and where a rail is lost.

The fit is a local linear regression u(v) whose window grows with the gauge in pixels, i.e.
with the rows one metre of track covers: a few rows far away, tens of rows near the camera.
It follows straight, curved and hilly track alike (no global model of the track's shape),
is computed for every row at once from cumulative sums, and is made robust by dropping hits
far from a first fit (a person standing on the rail, a sleeper end).
"""

from __future__ import annotations

import numpy as np


def local_linear(v: np.ndarray, u: np.ndarray, weight: np.ndarray, half_window: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local linear fit on consecutive rows ``v`` (ascending, step 1).

    Returns the fitted u on every row, and the total weight used (0 -> no data, NaN fit).
    ``half_window`` (rows, per row) sets the window [i - h, i + h].
    """
    n = len(v)
    w = np.where(weight > 0, weight, 0.0)
    uu = np.where(w > 0, u, 0.0)
    dv = v - v[0]  # small numbers keep the sums well conditioned

    def prefix(x):
        out = np.zeros(n + 1)
        np.cumsum(x, out=out[1:])
        return out

    s0, s1, s2 = prefix(w), prefix(w * dv), prefix(w * dv * dv)
    t0, t1 = prefix(w * uu), prefix(w * uu * dv)
    idx = np.arange(n)
    h = np.rint(half_window).astype(np.int64)
    lo = np.clip(idx - h, 0, n)
    hi = np.clip(idx + h + 1, 0, n)
    S0 = s0[hi] - s0[lo]
    S1 = s1[hi] - s1[lo]
    S2 = s2[hi] - s2[lo]
    T0 = t0[hi] - t0[lo]
    T1 = t1[hi] - t1[lo]
    with np.errstate(divide="ignore", invalid="ignore"):
        mv = S1 / S0
        mu = T0 / S0
        var = S2 / S0 - mv * mv
        cov = T1 / S0 - mv * mu
        # Too few rows spread too little: a local mean is the safer estimate.
        slope = np.where(var > 0.25, cov / var, 0.0)
        fit = mu + slope * (dv - mv)
    fit = np.where(S0 > 0, fit, np.nan)
    return fit, S0


def robust_smooth(
    v: np.ndarray, u: np.ndarray, found: np.ndarray, half_window: np.ndarray, reject_px: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Local linear fit with outlier rejection: hits farther than ``reject_px`` (or 3 robust
    sigmas, if larger) from a first fit are dropped and the fit repeated.
    Returns (fit, inliers)."""
    weight = found.astype(np.float64)
    fit, _ = local_linear(v, u, weight, half_window)
    inliers = found.copy()
    for _ in range(2):
        resid = np.abs(u - fit)
        ok = inliers & np.isfinite(resid)
        if ok.sum() < 3:
            break
        sigma = 1.4826 * np.median(resid[ok])
        limit = np.maximum(reject_px, 3.0 * sigma)
        new = found & np.isfinite(resid) & (resid <= limit)
        if np.array_equal(new, inliers):
            break
        inliers = new
        fit, _ = local_linear(v, u, inliers.astype(np.float64), half_window)
    return fit, inliers


def extent_from_bottom(found: np.ndarray, max_gap: np.ndarray | int) -> int:
    """Index of the topmost row of the run that starts at the lowest hit: scanning upwards,
    the rail is lost at the first gap of more than ``max_gap`` rows without a hit
    (``max_gap`` may vary per row). Returns len(found) when nothing was found.

    Rows are in ascending v (top of the image first), so "upwards" is decreasing index.
    """
    n = len(found)
    hits = np.flatnonzero(found)
    if hits.size == 0:
        return n
    gap_limit = np.broadcast_to(np.asarray(max_gap), (n,))
    # Rows between consecutive hits (scanning from the bottom), and the gap below the lowest.
    rev = hits[::-1]
    gaps = np.empty(rev.size, dtype=np.int64)
    gaps[0] = n - 1 - rev[0]
    gaps[1:] = rev[:-1] - rev[1:] - 1
    gaps[0] = 0  # the rail may enter the image from a side above the bottom row
    too_long = gaps > gap_limit[rev]
    broken = np.flatnonzero(too_long)
    return int(rev[broken[0] - 1]) if broken.size else int(rev[-1])


def trim_sparse_top(found: np.ndarray, top: int, window: int = 6, min_fraction: float = 0.5) -> int:
    """Move the top of a rail down past hits that are too sparse to be the rail (noise
    that happened to chain): the top row must start a ``window`` of rows at least
    ``min_fraction`` filled with hits."""
    n = len(found)
    if top >= n:
        return n
    c = np.zeros(n + 1)
    np.cumsum(found, out=c[1:])
    idx = np.arange(top, n)
    hi = np.minimum(idx + window, n)
    density = (c[hi] - c[idx]) / np.maximum(hi - idx, 1)
    good = np.flatnonzero(found[top:] & (density >= min_fraction))
    return int(top + good[0]) if good.size else n


def robust_line(x: np.ndarray, y: np.ndarray, min_points: int = 4) -> tuple[float, float] | None:
    """Least-squares line y = a + b x after dropping points beyond 3 robust sigmas of a first
    fit; None with too few points."""
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < min_points or np.ptp(x[ok]) <= 0:
        return None
    x, y = x[ok], y[ok]
    a, b = _line(x, y)
    resid = np.abs(y - (a + b * x))
    keep = resid <= max(3.0 * 1.4826 * np.median(resid), 0.5)
    if keep.sum() >= min_points and np.ptp(x[keep]) > 0:
        a, b = _line(x[keep], y[keep])
    return a, b


def _line(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    mx, my = x.mean(), y.mean()
    dx = x - mx
    b = float((dx * (y - my)).sum() / (dx * dx).sum())
    return float(my - b * mx), b
