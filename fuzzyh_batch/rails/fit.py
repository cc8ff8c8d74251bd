"""Smooth curves through per-row rail hits, and where a rail is lost.

The fit is a local quadratic regression u(v) whose window grows with the gauge in pixels, i.e.
with the rows one metre of track covers: a few rows far away, tens of rows near the camera.
It follows straight, curved and hilly track alike (no global model of the track's shape),
is computed for every row at once from cumulative sums, and is made robust by dropping hits
far from a first fit (a person standing on the rail, a sleeper end).
"""

from __future__ import annotations

import functools

import numpy as np


# np.count_nonzero of a whole array is this compiled function: called directly (a frame counts
# the hits of a hundred masks, where np.count_nonzero's wrapper is most of the cost).
try:
    from numpy._core.multiarray import count_nonzero as count_true
except ImportError:  # pragma: no cover - another numpy layout: np.count_nonzero itself
    count_true = np.count_nonzero


def local_fit(
    v: np.ndarray, u: np.ndarray, weight: np.ndarray, half_window: np.ndarray, windows: tuple | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Local quadratic fit on consecutive rows ``v`` (ascending, step 1): on every row i,
    the weighted least-squares parabola through the hits of rows [i - h_i, i + h_i],
    evaluated at row i. Quadratic rather than linear so that a curve bending fast far away
    is followed without bias; windows with too few hits fall back to a line or a mean.

    Returns the fitted u on every row, and the total weight used (0 -> no data, NaN fit).
    ``u`` and ``weight`` may hold several rails on the same rows, one per row of a 2-D array
    (each fitted on its own, the same numbers as one at a time). ``weight`` may be a hit
    mask (bool): the same numbers as its 0/1 weights, cheaper. ``windows``: the windows'
    bounds (``_window_bounds(half_window, len(v))``) where the caller made them already.
    """
    n = len(v)
    rails = weight.shape[:-1]  # () or (number of rails,)

    h, ends = windows if windows is not None else _window_bounds(half_window, n)
    mask_path = weight.dtype == np.bool_ and 16 * n**5 < 2**53 and v[-1] - v[0] == n - 1
    # x = v - v[0] (small numbers keep the sums well conditioned), its powers and the
    # multiples the moments below take: whole numbers (consecutive rows), so exact however
    # they are computed; for a mask, those of rows 0..n-1, made once per length.
    x, x2, x3, x4, x_2, x_3, x_4, x2_3, x2_6, x3_4 = _row_terms(n) if mask_path else _terms_of(v - v[0])
    if mask_path:
        # 0/1 weights: the window sums of w x^k (k = 0..4) are whole numbers below 2^53, as
        # are the moments C below (at most 16 n^5): exact in any order, so summed as
        # integers (a cumulative integer sum is several times cheaper than a float one).
        int_powers, float_powers = _row_powers(n)
        R = _window_sums(np.multiply(weight, int_powers[:, None, :] if rails else int_powers), ends)
        R = R.astype(np.float64)
        # The window sums of u x^k (k = 0..2): float cumulative sums, row by row as before.
        uu = np.where(weight, u, 0.0)
        Q = _window_sums(np.multiply(uu, float_powers[:, None, :] if rails else float_powers), ends)
    else:
        w = np.where(weight > 0, weight, 0.0)
        uu = np.where(w > 0, u, 0.0)
        # The window sums of w x^k (k = 0..4) and w u x^k (k = 0..2), all from one cumulative
        # sum (row by row, as separate ones would add).
        wu = w * uu
        terms = np.empty((8,) + w.shape)
        terms[0] = w
        np.multiply(w, x, out=terms[1])
        np.multiply(w, x2, out=terms[2])
        np.multiply(w, x3, out=terms[3])
        np.multiply(w, x4, out=terms[4])
        terms[5] = wu
        np.multiply(wu, x, out=terms[6])
        np.multiply(wu, x2, out=terms[7])
        sums = _window_sums(terms, ends)
        R, Q = sums[:5], sums[5:]
    # Moments about row i itself (binomial expansion of (x - a)^k).
    # (x_k is k x, x2_k is k x^2, and so on.)
    a = x
    C0 = R[0]
    C1 = R[1] - a * R[0]
    C2 = R[2] - x_2 * R[1] + x2 * R[0]
    C3 = R[3] - x_3 * R[2] + x2_3 * R[1] - x3 * R[0]
    C4 = R[4] - x_4 * R[3] + x2_6 * R[2] - x3_4 * R[1] + x4 * R[0]
    D0 = Q[0]
    D1 = Q[1] - a * Q[0]
    D2 = Q[2] - x_2 * Q[1] + x2 * Q[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        mean = D0 / C0
        # Line: u = c0 + c1 (v - v_i).
        det2 = C0 * C2 - C1 * C1
        line = (D0 * C2 - C1 * D1) / det2
        # Parabola, by Cramer's rule for its value at row i.
        minor = C2 * C4 - C3 * C3
        det3 = C0 * minor - C1 * (C1 * C4 - C3 * C2) + C2 * (C1 * C3 - C2 * C2)
        num3 = D0 * minor - C1 * (D1 * C4 - C3 * D2) + C2 * (D1 * C3 - C2 * D2)
        quad = num3 / det3
        # Enough spread for a line: variance > 1/4 row^2; for a parabola: at least 5 hits
        # and a well-conditioned system.
        line_ok = det2 > 0.25 * C0 * C0
        quad_ok = (C0 >= 5) & (det3 > 1e-3 * C0 * np.maximum(C2, 1e-12) * np.maximum(C4, 1e-12))
        # Near the end of a rail (or of a gap) the hits lie on one side of the row: a
        # parabola through a few of them would extrapolate wildly, a line does not; through
        # ten or more, the parabola follows a curve to its end, where a line would not.
        quad_ok &= (np.abs(C1 / C0) <= 0.35 * np.maximum(h, 1)) | (C0 >= 10)
    fit = np.where(quad_ok, quad, np.where(line_ok, line, mean))
    fit = np.where(C0 > 0, fit, np.nan)
    return fit, C0


def _window_bounds(half_window: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """local_fit's half windows in rows, and its windows' ends on rows 0..n-1: [hi, lo]
    (rows [lo_i, hi_i) around row i), as _window_sums takes them."""
    idx = np.arange(n)
    h = np.rint(half_window).astype(np.int64)
    lo = np.minimum(np.maximum(idx - h, 0), n)
    hi = np.minimum(np.maximum(idx + h + 1, 0), n)
    return h, np.concatenate([hi, lo])


def _window_sums(terms: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Sums of ``terms`` (..., n) over the rows [lo_i, hi_i) of every row i (``ends``:
    [hi, lo]), from their cumulative sums along the last axis (each row of terms summed in
    order, as np.cumsum does; on a 2-D view, where it is cheaper)."""
    n = terms.shape[-1]
    flat = terms.reshape(-1, n)
    c = np.zeros((flat.shape[0], n + 1), dtype=terms.dtype)
    flat.cumsum(axis=1, out=c[:, 1:])
    at = c.take(ends, axis=1)  # take: one gather, cheaper than indexing
    return (at[:, :n] - at[:, n:]).reshape(terms.shape)


def _terms_of(x: np.ndarray) -> tuple[np.ndarray, ...]:
    """x, x^2, x^3, x^4, 2x, 3x, 4x, 3x^2, 6x^2, 4x^3 (local_fit's moments)."""
    x2 = x * x
    x3, x4 = x2 * x, x2 * x2
    return x, x2, x3, x4, 2 * x, 3 * x, 4 * x, 3 * x2, 6 * x2, 4 * x3


@functools.lru_cache(maxsize=64)
def _row_terms(n: int) -> tuple[np.ndarray, ...]:
    """_terms_of the rows 0..n-1 as floats, read-only."""
    terms = _terms_of(np.arange(n, dtype=np.float64))
    for t in terms:
        t.flags.writeable = False
    return terms


@functools.lru_cache(maxsize=64)
def _row_powers(n: int) -> tuple[np.ndarray, np.ndarray]:
    """x^0..x^4 as integers and x^0..x^2 as floats for x = 0..n-1 (local_fit's rows; the
    same few lengths every frame), read-only."""
    x = np.arange(n, dtype=np.int64)
    int_powers = np.stack([np.ones(n, dtype=np.int64), x, x * x, x**3, x**4])
    float_powers = int_powers[:3].astype(np.float64)
    int_powers.flags.writeable = False
    float_powers.flags.writeable = False
    return int_powers, float_powers


def robust_smooth(
    v: np.ndarray, u: np.ndarray, found: np.ndarray, half_window: np.ndarray, reject_px: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Local fit with outlier rejection: hits farther than ``reject_px`` (or 3 robust
    sigmas, if larger) from a first fit are dropped and the fit repeated.
    Returns (fit, inliers). Several rails on the same rows (2-D ``u`` and ``found``, one
    rail per row) are fitted together, each as on its own."""
    if u.ndim == 1:
        fit, inliers = robust_smooth(v, u[None], found[None], half_window, reject_px)
        return fit[0], inliers[0]
    windows = _window_bounds(half_window, len(v))  # the same windows for the fits again
    fit, _ = local_fit(v, u, found, half_window, windows)
    inliers = found.copy()
    pending = list(range(len(u)))
    for _ in range(2):
        again = []
        for i in pending:
            resid = np.abs(u[i] - fit[i])
            ok = inliers[i] & np.isfinite(resid)
            if count_true(ok) < 3:
                continue
            sigma = 1.4826 * median(resid[ok])
            limit = np.maximum(reject_px, 3.0 * sigma)
            new = found[i] & np.isfinite(resid) & (resid <= limit)
            if not count_true(new != inliers[i]):  # np.array_equal
                continue
            inliers[i] = new
            again.append(i)
        if not again:
            break
        fit[again] = local_fit(v, u[again], inliers[again], half_window, windows)[0]
        pending = again
    return fit, inliers


def extent_from_bottom(found: np.ndarray, max_gap: np.ndarray | int) -> int:
    """Index of the topmost row of the run that starts at the lowest hit: scanning upwards,
    the rail is lost at the first gap of more than ``max_gap`` rows without a hit
    (``max_gap`` may vary per row). Returns len(found) when nothing was found.

    Rows are in ascending v (top of the image first), so "upwards" is decreasing index.
    """
    n = len(found)
    hits = found.nonzero()[0]
    if hits.size == 0:
        return n
    gap_limit = np.asarray(max_gap)
    # Rows between consecutive hits (scanning from the bottom); none below the lowest hit
    # (the rail may enter the image from a side above the bottom row).
    rev = hits[::-1]
    gaps = np.empty(rev.size, dtype=np.int64)
    gaps[1:] = rev[:-1] - rev[1:] - 1
    gaps[0] = 0
    too_long = gaps > (gap_limit.take(rev) if gap_limit.size > 1 else gap_limit)  # per row, or one for all
    broken = too_long.nonzero()[0]
    return int(rev[broken[0] - 1]) if broken.size else int(rev[-1])


def trim_sparse_top(
    found: np.ndarray, top: int, window: int = 6, min_fraction: float = 0.5, measured: np.ndarray | None = None
) -> int:
    """Move the top of a rail down past hits that are too sparse to be the rail (noise
    that happened to chain): the top row must start a ``window`` of rows at least
    ``min_fraction`` filled with hits, counting only the ``measured`` rows (default all)."""
    n = len(found)
    if top >= n:
        return n
    measured = np.ones(n, dtype=bool) if measured is None else measured
    hits, rows = np.zeros(n + 1), np.zeros(n + 1)
    found.cumsum(out=hits[1:])
    measured.cumsum(out=rows[1:])
    idx = np.arange(top, n)
    hi = np.minimum(idx + window, n)
    density = (hits.take(hi) - hits[top:n]) / np.maximum(rows.take(hi) - rows[top:n], 1)  # hits[idx], rows[idx]
    good = (found[top:] & (density >= min_fraction)).nonzero()[0]
    return int(top + good[0]) if good.size else n


def median(values) -> np.floating:
    """np.median of a float array (flattened), the same number, without its overhead (a
    frame takes some forty medians of a few dozen values, where the overhead is most of the
    cost): the middle value, or the mean of the two, of a partition; NaN when any is NaN or
    there are none."""
    a = np.asarray(values).ravel()
    n = a.size
    if n == 0:
        return np.float64(np.nan)
    k = n // 2
    part = a.copy()  # np.partition's copy and partition, without its dispatch
    part.partition((k - 1, k, n - 1) if n % 2 == 0 else (k, n - 1))
    if np.isnan(part[-1]):
        return part[-1]
    return part[k] if n % 2 else (part[k - 1] + part[k]) / 2


def std(values: np.ndarray) -> np.floating:
    """np.std of a float array (all of it): the steps of numpy's own (numpy/_core/_methods.py
    _var and _std, ddof 0), so the same number, without its dispatch and checks."""
    a = np.asarray(values)
    count = np.intp(a.size)
    mean = np.add.reduce(a, axis=None, keepdims=True)
    mean = np.true_divide(mean, count, out=mean, casting="unsafe", subok=False)
    dev = np.subtract(a, mean)
    np.square(dev, out=dev)
    var = np.add.reduce(dev, axis=None)
    var = var.dtype.type(var / count)
    return var.dtype.type(np.sqrt(var))


def _sum(a: np.ndarray) -> np.floating:
    """a.sum(): the reduction it comes down to, without the method's wrapper."""
    return np.add.reduce(a, axis=None)


def _max(a: np.ndarray) -> np.floating:
    """a.max(), likewise."""
    return np.maximum.reduce(a, axis=None)


def _min(a: np.ndarray) -> np.floating:
    """a.min(), likewise."""
    return np.minimum.reduce(a, axis=None)


def robust_line(x: np.ndarray, y: np.ndarray, min_points: int = 4) -> tuple[float, float] | None:
    """Least-squares line y = a + b x after dropping points beyond 3 robust sigmas of a first
    fit; None with too few points."""
    ok = np.isfinite(x) & np.isfinite(y)
    if count_true(ok) < len(ok):  # all finite (the usual case): as they are
        x, y = x[ok], y[ok]
    if len(x) < min_points or _max(x) - _min(x) <= 0:
        return None
    a, b = _line(x, y)
    resid = np.abs(y - (a + b * x))
    keep = resid <= max(3.0 * 1.4826 * median(resid), 0.5)
    x, y = x[keep], y[keep]
    if len(x) >= min_points and _max(x) - _min(x) > 0:
        a, b = _line(x, y)
    return a, b


def _line(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    mx, my = _sum(x) / len(x), _sum(y) / len(y)  # np.mean's sum and division, without its overhead
    dx = x - mx
    b = float(_sum(dx * (y - my)) / _sum(dx * dx))
    return float(my - b * mx), b


def sharpen_end(found: np.ndarray, strength: np.ndarray, top: int, blur_rows: int = 6, plateau_rows: int = 6) -> int:
    """Where a rail really ends, given the ridge strength on each row (ascending v).

    Smoothing along the rail (which lets faint far rails be found at all) smears the end of
    a rail a few rows upwards. The strength along the rail is then a blurred step; its end
    is where it falls to half of the plateau just below.
    """
    n = len(found)
    lo = top + blur_rows
    plateau = strength[lo : lo + plateau_rows][found[lo : lo + plateau_rows]]
    if plateau.size < 3:
        return top
    half = 0.5 * float(median(plateau))
    strong = (found[top:lo] & (strength[top:lo] >= half)).nonzero()[0]
    return int(top + strong[0]) if strong.size else min(lo, n)


def gradient(f: np.ndarray, x: np.ndarray | None = None, step: float = 1.0) -> np.ndarray:
    """np.gradient of a 1-D float array (at least 2 values), on the coordinates ``x`` or
    ``step`` apart: the same numbers, the same arithmetic, without its generic overhead
    (a frame takes a few dozen gradients of a few hundred values). Evenly spaced (no ``x``),
    ``f`` may hold several arrays, one per row of a 2-D array: each one's gradient, the same
    numbers as one at a time."""
    f = np.asarray(f, dtype=np.float64)
    out = np.empty_like(f)
    if x is not None:
        x = np.asarray(x, dtype=np.float64)
        dx = x[1:] - x[:-1]  # np.diff
        if count_true(dx == dx[0]) == len(dx):
            x, step = None, dx[0]  # np.gradient's shortcut for even spacing
    if x is None:
        out[..., 1:-1] = (f[..., 2:] - f[..., :-2]) / (2.0 * step)
        out[..., 0] = (f[..., 1] - f[..., 0]) / step
        out[..., -1] = (f[..., -1] - f[..., -2]) / step
        return out
    dx1, dx2 = dx[:-1], dx[1:]
    a = -(dx2) / (dx1 * (dx1 + dx2))
    b = (dx2 - dx1) / (dx1 * dx2)
    c = dx1 / (dx2 * (dx1 + dx2))
    out[1:-1] = a * f[:-2] + b * f[1:-1] + c * f[2:]
    out[0] = (f[1] - f[0]) / dx[0]
    out[-1] = (f[-1] - f[-2]) / dx[-1]
    return out


def polyval_at(p: np.ndarray, x: float) -> float:
    """np.polyval at one point: the same Horner steps in floats, without its array overhead."""
    x = float(x)
    y = 0.0
    for c in p.tolist():
        y = y * x + c
    return y


def polyval(p: np.ndarray, x: np.ndarray) -> np.ndarray:
    """np.polyval of a float array: the same Horner steps from zeros, without its wrapper."""
    y = np.zeros_like(x)
    for c in p.tolist():
        y = y * x + c
    return y


def clip(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """np.clip of a float array (lo <= hi): the same numbers, NaN kept, without its dispatch
    (a frame clips a few dozen small arrays)."""
    return np.minimum(np.maximum(values, lo), hi)


def nan_to_zero(values) -> np.ndarray:
    """np.nan_to_num(values, nan=0.0) as float64, without its cost when all are finite (the
    usual case: a frame asks for it a few dozen times)."""
    a = np.asarray(values, dtype=np.float64)
    return a if count_true(np.isfinite(a)) == a.size else np.nan_to_num(a, nan=0.0)


_EPS = float(np.finfo(np.float64).eps)

try:  # what np.interp calls for real values, for interp below
    from numpy._core.multiarray import interp as _compiled_interp
except ImportError:  # pragma: no cover - another numpy layout: np.interp itself
    _compiled_interp = np.interp


def interp(x, xp, fp, left=None, right=None) -> np.ndarray:
    """np.interp of real values: the same compiled function, without its dispatch (a frame
    interpolates some thirty times)."""
    return _compiled_interp(x, xp, fp, left, right)


try:  # the gufunc np.linalg.lstsq calls, for lstsq below
    from numpy.linalg import _umath_linalg
except ImportError:  # pragma: no cover - a numpy without it: np.linalg.lstsq itself
    _umath_linalg = None


def lstsq(a: np.ndarray, b: np.ndarray, rcond: float | None = None) -> np.ndarray:
    """np.linalg.lstsq(a, b, rcond)[0] for a float64 matrix and vector: the same LAPACK call,
    without its type checks and error-state set-up (a frame fits a few dozen small systems).
    Where that gives anything but finite numbers, np.linalg.lstsq itself (which raises)."""
    if _umath_linalg is not None and a.dtype == np.float64 and b.dtype == np.float64 and a.ndim == 2 and b.ndim == 1:
        m, n = a.shape
        if m > 0 and n > 0 and m == len(b):
            rc = _EPS * max(m, n) if rcond is None else rcond
            x = _umath_linalg.lstsq(a, b[:, None], rc, signature="ddd->ddid")[0].ravel()  # a fresh array
            if count_true(np.isfinite(x)) == n:
                return x
    return np.linalg.lstsq(a, b, rcond=rcond)[0]


def polyfit(x: np.ndarray, y: np.ndarray, deg: int, low_first: bool = False) -> np.ndarray:
    """np.polyfit(x, y, deg) (highest power first), or with ``low_first``
    np.polynomial.polynomial.polyfit(x, y, deg) (lowest first): the same least squares on
    the same scaled matrix, so the same numbers, without their checks and wrapping (most of
    the cost of a fit to a dozen points, which a frame does dozens of times)."""
    x = np.asarray(x, dtype=np.float64) + 0.0
    y = np.asarray(y, dtype=np.float64) + 0.0
    if low_first:
        lhs, scale = _low_first_design(x, deg)
        c = lstsq(lhs, y, len(x) * _EPS)
        return (c.T / scale).T
    lhs, scale = _high_first_design(x, deg)
    c = lstsq(lhs, y, len(x) * _EPS)
    return (c.T / scale).T


def polyfit_each(x: np.ndarray, ys, deg: int) -> list[np.ndarray]:
    """polyfit(x, y, deg) of each y in ``ys`` on the same x: the same numbers, the scaled
    matrix made once (both rails fitted on the same rows)."""
    x = np.asarray(x, dtype=np.float64) + 0.0
    lhs, scale = _high_first_design(x, deg)
    return [(lstsq(lhs, np.asarray(y, dtype=np.float64) + 0.0, len(x) * _EPS).T / scale).T for y in ys]


def _high_first_design(x: np.ndarray, deg: int) -> tuple[np.ndarray, np.ndarray]:
    """The scaled matrix and column scales of np.polyfit(x, ., deg): np.vander(x, deg + 1)
    (x^deg .. x^0, each power the one after it times x), divided by its column norms."""
    lhs = np.empty((len(x), deg + 1))
    lhs[:, deg] = 1.0
    if deg >= 1:
        lhs[:, deg - 1] = x
    for k in range(deg - 2, -1, -1):
        np.multiply(lhs[:, k + 1], x, out=lhs[:, k])
    scale = np.sqrt(np.add.reduce(lhs * lhs, axis=0))
    lhs /= scale
    return lhs, scale


def _low_first_design(x: np.ndarray, deg: int) -> tuple[np.ndarray, np.ndarray]:
    """The scaled matrix and column scales of np.polynomial.polynomial.polyfit(x, ., deg)
    (polyvander, column norms along its rows)."""
    powers = np.empty((deg + 1, len(x)))
    powers[0] = x * 0 + 1
    for k in range(1, deg + 1):
        powers[k] = x if k == 1 else powers[k - 1] * x
    scale = np.sqrt(np.add.reduce(np.square(powers), axis=1))
    scale[scale == 0] = 1
    return powers.T / scale, scale


def polyfit_rows(y: np.ndarray, deg: int) -> np.ndarray:
    """polyfit(np.arange(len(y)), y, deg, low_first=True), lowest power first: the same
    numbers, the matrix made once per length (a curve's end lines are fitted to its first
    or last dozen rows, a few times a frame)."""
    lhs, scale = _rows_design(len(y), deg)
    c = lstsq(lhs, np.asarray(y, dtype=np.float64) + 0.0, len(y) * _EPS)
    return (c.T / scale).T


@functools.lru_cache(maxsize=64)
def _rows_design(n: int, deg: int) -> tuple[np.ndarray, np.ndarray]:
    """_low_first_design of the rows 0..n-1, read-only."""
    lhs, scale = _low_first_design(np.arange(n, dtype=np.float64), deg)
    lhs.flags.writeable = False
    scale.flags.writeable = False
    return lhs, scale
