"""The fast Mamdani engine: one system, evaluated for many input tuples at once.

It reproduces scikit-fuzzy's ``ControlSystemSimulation`` (min for AND, max for aggregation,
centroid defuzzification) step by step, vectorised over N inputs:

1. Inputs are clipped to their universes (scikit-fuzzy's ``clip_to_bounds``) and fuzzified
   by linear interpolation of each set sampled on the universe.
2. Firing strength of each rule = min over its antecedent memberships: (N, R).
3. Cut of each output set = max over the rules that conclude it: (N, T).
4. Defuzzification exactly as scikit-fuzzy does it: the output universe is extended, per
   input, by the points where each set's sampled membership crosses its cut level; on that
   extended universe the aggregated membership max_t min(cut_t, mf_t(y)) is taken as linear
   between points, and its centroid computed exactly (trapezoids).

All sampled sets, interpolation tables and rule index arrays are built once, in the
constructor; a call is a fixed, short sequence of numpy operations and no Python loop over
inputs, rules or sets.

Where no rule fires (possible only when a system's rules leave input combinations
uncovered; see :meth:`MamdaniSystem.require_coverage`) the output is NaN, where scikit-fuzzy
raises an error.
"""

from __future__ import annotations

import functools

import numpy as np

from fuzzyh_batch.fuzzy.system import MamdaniSystem

try:  # numpy's compiled interp, without the Python wrapper's checks (a call costs ~1 us less)
    from numpy._core.multiarray import interp as _interp
except ImportError:  # pragma: no cover - other numpy layouts
    _interp = np.interp
try:  # the clip ufunc: min(max(x, lo), hi) in one call, without np.clip's Python wrapper
    from numpy._core.umath import clip as _clip
except ImportError:  # pragma: no cover - other numpy layouts
    def _clip(x, lo, hi):
        return np.minimum(np.maximum(x, lo), hi)


_CACHED_ROWS = 64  # arrays for up to this many rows are kept per engine (see MamdaniEngine._row_arrays)


@functools.lru_cache(maxsize=1024)
def row_offsets(n: int, stride: int, width: int = 1) -> np.ndarray:
    """(n, width) read-only, row i all i stride: the flat index of each row's first element of
    an (n, stride) array (cached: frames keep having the same number of detections; full
    width, as numpy is much faster on operands of one shape than on broadcast ones)."""
    offsets = np.repeat((np.arange(n, dtype=np.intp) * stride)[:, None], width, axis=1)
    offsets.setflags(write=False)
    return offsets


def _stacked_table(xs: list[np.ndarray], fs: list[np.ndarray], spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Several piecewise-linear functions as one ``np.interp`` table: function j is shifted by
    ``j * spacing`` along x (each must span at most half the spacing) and padded flat on both
    sides, so that a query within its own shifted domain never interpolates into a neighbour."""
    xp, fp = [], []
    for j, (x, f) in enumerate(zip(xs, fs)):
        off = j * spacing
        xp.append(np.concatenate([[off - 0.2 * spacing], x + off, [off + 0.7 * spacing]]))
        fp.append(np.concatenate([[f[0]], f, [f[-1]]]))
    return np.concatenate(xp), np.concatenate(fp)


class MamdaniEngine:
    """Vectorised evaluation of a :class:`MamdaniSystem`.

    ``evaluate(x_1, ..., x_n)`` takes one array per input variable (same shape, any values;
    they are clipped to the universes) and returns the crisp output, same shape.
    """

    def __init__(self, system: MamdaniSystem):
        self.system = system
        # --- fuzzification: all sets of an input in one interpolation table
        self._inputs = []
        for var in system.inputs:
            u = var.universe
            span = float(u[-1] - u[0])
            spacing = 2.0 * span
            rel = u - u[0]
            xp, fp = _stacked_table([rel] * len(var.sets), list(var.memberships()), spacing)
            # query for set j at x: (x - u0) + j * spacing
            shifts = (np.arange(len(var.sets), dtype=np.float64) * spacing - u[0])[:, None]
            self._inputs.append((float(u[0]), float(u[-1]), shifts, xp, fp))

        # --- rules, grouped by consequent: an (Rmax, T) table of antecedent set indices per
        # input, column t the rules of output set t (padded by repeating its first rule, which
        # leaves the max unchanged), so one take, one min and one max give every set's cut.
        ante, cons = system.rule_indices()
        self._used_terms = np.unique(cons)
        groups = [np.flatnonzero(cons == t) for t in self._used_terms]
        width = max(len(g) for g in groups)
        padded = np.array([np.concatenate([g, np.full(width - len(g), g[0])]) for g in groups], dtype=np.intp)
        self._ante = [np.ascontiguousarray(ante[padded.T, k]) for k in range(ante.shape[1])]  # (Rmax, T) each

        # --- output: sampled sets (used ones only: scikit-fuzzy ignores sets no rule concludes)
        out = system.output
        y = out.universe
        m = out.memberships()[self._used_terms]  # (T, U)
        self._y = y
        t = len(m)
        # Inverse of each set's rising and falling edge, cut level -> where the edge meets it,
        # as one table of 2T functions (rising edges first). When every edge is a straight
        # line (set breakpoints on the universe, as FuzzyVariable.on_grid makes them), the
        # crossing is a + b * cut, clamped to the edge's ends: cheaper than interpolating.
        edges_x, edges_f = [], []
        for side in ("rise", "fall"):
            for mt in m:
                levels, where = _edge(mt, y, side)
                edges_x.append(levels)
                edges_f.append(where)
        self._edge_offsets = np.arange(2 * t, dtype=np.float64) * 2.0
        self._edge_sets = np.tile(np.arange(t), 2)  # the set of each edge
        self._edges = _stacked_table(edges_x, edges_f, 2.0)
        self._edge_lines = _straight_edges(edges_x, edges_f)
        self._halves = np.full(2 * t, 0.5)
        self._sixths = np.full(2 * t, 1.0 / 6.0)
        # The sets that are non-zero at each universe point (K per point) and on each universe
        # interval (K2 per interval), with their sampled values: the aggregated membership
        # needs only those. Tables are slot-major, (rows, U - 1) or (K, U): a take by interval
        # index gives (rows, N, 2T), whose rows are contiguous (N, 2T) arrays, and numpy is
        # much faster on contiguous arrays of one shape than on strided or broadcast ones.
        positive = m > 0
        self._point_terms, self._point_values = _active_sets(m, positive)  # (K, U)
        on_interval = positive[:, :-1] | positive[:, 1:]
        terms, m_left = _active_sets(m[:, :-1], on_interval)
        _, m_right = _active_sets(m[:, 1:], on_interval)
        self._n_interval_slots = k2 = len(terms)
        # Per interval, one column: y_k, y_k+1, then per slot the membership at y_k, at y_k+1
        # and at y_k again, then per slot 0, 0 and its slope (per unit of y): one take gives
        # all of them for every extra point, and base + slopes (p - y_k) is the membership of
        # each slot at y_k, y_k+1 and p at once (3 K2, N, 2T) (adding 0 (p - y_k) changes
        # nothing). The set of each of these 3 K2 rows, for the cut levels to compare with.
        slope = (m_right - m_left) / np.diff(y)
        zero = np.zeros_like(slope)
        base = np.stack([m_left, m_right, m_left], axis=1).reshape(3 * k2, -1)
        slopes = np.stack([zero, zero, slope], axis=1).reshape(3 * k2, -1)
        self._iv_table = np.ascontiguousarray(np.concatenate([y[None, :-1], y[None, 1:], base, slopes], axis=0))
        self._iv_slices = (2, 2 + 3 * k2, 2 + 6 * k2)
        self._iv_term = np.ascontiguousarray(np.repeat(terms, 3, axis=0))  # (3 K2, U - 1)
        self._n_terms = t
        self._y_inner = y[1:-1].copy()
        self._weights = np.stack(_trapezoid_weights(y), axis=1)  # (U, 2): area and moment
        self._by_rows: dict[int, tuple] = {}

    def _row_arrays(self, n: int) -> tuple:
        """Arrays that depend only on the number of rows N, at full shape (cached for small N:
        frames keep having the same few detections): per interval-table row, the flat index
        of each row's first cut level (3 K2, N, 2T); the flat cut index (K, N, U) and value
        (K, N, U) of each universe point's active sets; the edge lines' a and b (N, 2T)."""
        got = self._by_rows.get(n)
        if got is not None:
            return got
        t2 = 2 * self._n_terms
        rows = np.arange(n, dtype=np.intp)[:, None] * self._n_terms  # (N, 1)
        k, u = self._point_values.shape
        got = [
            np.broadcast_to(rows, (3 * self._n_interval_slots, n, t2)),
            self._point_terms[:, None, :] + rows,
            np.broadcast_to(self._point_values[:, None, :], (k, n, u)),
        ]
        got += [np.broadcast_to(x, (n, t2)) for x in self._edge_lines[:2]] if self._edge_lines is not None else [None, None]
        if n <= _CACHED_ROWS:
            got = [None if x is None else np.ascontiguousarray(x) for x in got]
            for x in got:
                if x is not None:
                    x.setflags(write=False)
            if len(self._by_rows) >= _CACHED_ROWS:
                self._by_rows.clear()
            self._by_rows[n] = got = tuple(got)
        return got

    @property
    def output_universe(self) -> np.ndarray:
        return self._y

    def evaluate(self, *inputs) -> np.ndarray:
        shape = np.shape(inputs[0])
        with np.errstate(invalid="ignore"):
            return self.defuzzify(self.output_cuts(*inputs)).reshape(shape)

    def output_cuts(self, *inputs) -> np.ndarray:
        """(N, T): the level at which each used output set is cut (max of its rules' firing
        strengths), for the flattened inputs."""
        if len(inputs) != len(self._inputs):
            raise TypeError(f"expected {len(self._inputs)} inputs, got {len(inputs)}")
        firing = None
        for x, (lo, hi, shifts, xp, fp), idx in zip(inputs, self._inputs, self._ante):
            if not (isinstance(x, np.ndarray) and x.ndim == 1):
                x = np.asarray(x, dtype=np.float64).reshape(-1)
            mu = _interp(_clip(x, lo, hi) + shifts, xp, fp)  # (S, N)
            mu = mu.take(idx, axis=0)  # (Rmax, T, N): membership in each rule's antecedent set
            firing = mu if firing is None else np.minimum(firing, mu, out=firing)
        # Reducing over the leading axis is an element-wise max of slices: fast in numpy.
        return np.ascontiguousarray(np.maximum.reduce(firing, axis=0).T)

    def defuzzify(self, cuts: np.ndarray) -> np.ndarray:
        """(N,) centroid of the aggregated output set for (N, T) cut levels (NaN where all
        cuts are zero). Call under ``np.errstate(invalid="ignore")`` to silence that case."""
        n = len(cuts)
        row_cuts, point_index, point_values, edge_a, edge_b = self._row_arrays(n)
        # Extra universe points: where each set's rising and falling edge meets its cut.
        edge_cuts = cuts.take(self._edge_sets, axis=1)
        if self._edge_lines is not None:
            lo, hi = self._edge_lines[2:]
            pts = edge_cuts * edge_b  # (N, 2T): a + b cut
            pts += edge_a
            if lo is not None:  # some edge does not span the levels 0..1: clamp to its ends
                pts = np.minimum(np.maximum(pts, lo, out=pts), hi, out=pts)
        else:
            pts = _interp(edge_cuts + self._edge_offsets, *self._edges)
        pts.sort(axis=1)
        k = self._y_inner.searchsorted(pts, side="right")  # universe interval of each point
        iv = self._iv_table.take(k, axis=1)  # (2 + 6 K2, N, 2T)
        base, slopes, end = self._iv_slices
        yk, yk1 = iv[0], iv[1]
        # Aggregated membership g = max_t min(cut_t, mf_t) at the two universe points around
        # each extra point and at the point itself, from the K2 sets active on that interval
        # (each linear there); then at every universe point.
        g3 = iv[slopes:end] * (pts - yk)
        g3 += iv[base:slopes]
        np.minimum(g3, cuts.take(self._iv_term.take(k, axis=1) + row_cuts), out=g3)
        g3 = _max_over_first(g3.reshape(self._n_interval_slots, 3, n, len(self._edge_sets)))
        g_left, g_right, g_pts = g3[0], g3[1], g3[2]  # at y_k, y_k+1, p
        g_base = cuts.take(point_index)
        g_base = _max_over_first(np.minimum(g_base, point_values, out=g_base))  # (N, U)
        # Area and first moment of the polyline through the universe points alone (linear in g)...
        area_moment = g_base.dot(self._weights)
        # ... then insert the extra points in increasing order. Inserting p between its
        # current neighbours L and R adds a triangle of base R - L and height
        # g(p) - chord(p): area ((g(p) - g(L)) (R - L) - (g(R) - g(L)) (p - L)) / 2, centroid
        # (L + p + R) / 3. R is the universe point after p; L is the previous extra point if it
        # lies in the same interval, else y_k (the larger of the two: an earlier point in
        # another interval lies before y_k).
        left = yk.copy()
        np.maximum(pts[:, :-1], yk[:, 1:], out=left[:, 1:])
        np.copyto(g_left[:, 1:], g_pts[:, :-1], where=pts[:, :-1] >= yk[:, 1:])
        d_area2 = (g_pts - g_left) * (yk1 - left) - (g_right - g_left) * (pts - left)  # twice the area
        area = area_moment[:, 0] + d_area2.dot(self._halves)
        moment = area_moment[:, 1] + (d_area2 * (left + pts + yk1)).dot(self._sixths)
        return moment / area  # 0 / 0 = NaN where no rule fires


def _edge(mt: np.ndarray, y: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
    """The rising (or falling) edge of a sampled unimodal set as (levels increasing, where):
    from the last zero before the peak to the peak (or from the peak to the first zero after
    it). Interpolating it at a level c gives the point where the edge crosses c, as
    scikit-fuzzy's ``_interp_universe_fast`` finds it; levels outside the edge give its end
    points, which are universe points already (scikit-fuzzy adds nothing there)."""
    peak = mt.max()
    if side == "rise":
        top = int(np.argmax(mt == peak))
        zeros = np.flatnonzero(mt[:top] == 0)
        lo = int(zeros[-1]) if len(zeros) else 0
        levels, where = mt[lo : top + 1], y[lo : top + 1]
    else:
        top = len(mt) - 1 - int(np.argmax(mt[::-1] == peak))
        zeros = np.flatnonzero(mt[top:] == 0)
        hi = top + int(zeros[0]) if len(zeros) else len(mt) - 1
        levels, where = mt[top : hi + 1][::-1], y[top : hi + 1][::-1]
    if len(levels) < 2:  # no edge on this side: a shoulder at the end of the universe
        return np.array([0.0, 1.0]), np.array([where[0], where[0]])
    return levels, where


def _max_over_first(values: np.ndarray) -> np.ndarray:
    """Max over a short first axis as element-wise maxima of its (contiguous) slices."""
    out = values[0]
    for j in range(1, len(values)):
        out = np.maximum(out, values[j])
    return out


def _straight_edges(levels: list[np.ndarray], where: list[np.ndarray]):
    """(a, b, low, high) per edge if every edge's points lie on where = a + b * level (to
    rounding), else None. low and high are None when every edge spans the levels 0 to 1
    (cuts are in [0, 1], so no clamping is needed)."""
    a, b, lo, hi = [], [], [], []
    spans = all(lv[0] == 0.0 and lv[-1] == 1.0 for lv in levels)
    for lv, wh in zip(levels, where):
        slope = (wh[-1] - wh[0]) / (lv[-1] - lv[0])
        line = wh[0] + slope * (lv - lv[0])
        if np.abs(line - wh).max() > 1e-12 * max(1.0, np.abs(wh).max()):
            return None
        a.append(wh[0] - slope * lv[0])
        b.append(slope)
        lo.append(min(wh[0], wh[-1]))
        hi.append(max(wh[0], wh[-1]))
    if spans:
        return np.array(a), np.array(b), None, None
    return tuple(np.array(x) for x in (a, b, lo, hi))


def _active_sets(values: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For (T, P) values and an activity mask, (K, P) set indices and values of the active
    sets per column (K = most active in any column; padded with set 0 and value 0)."""
    k = max(1, int(active.sum(axis=0).max()))
    terms = np.zeros((k, values.shape[1]), dtype=np.intp)
    vals = np.zeros((k, values.shape[1]))
    for j in range(values.shape[1]):
        idx = np.flatnonzero(active[:, j])
        terms[: len(idx), j] = idx
        vals[: len(idx), j] = values[idx, j]
    return terms, vals


def _trapezoid_weights(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weights w_a, w_m with area = g @ w_a and moment = g @ w_m for the polyline through
    (y_i, g_i): per segment of width h, area h (g1 + g2) / 2 and moment
    h y1 (g1 + g2) / 2 + h^2 (g2 + g1 / 2) / 3 (scikit-fuzzy's exact trapezoid centroid)."""
    h = np.diff(y)
    w_area = np.zeros(len(y))
    w_moment = np.zeros(len(y))
    w_area[:-1] += 0.5 * h
    w_area[1:] += 0.5 * h
    w_moment[:-1] += 0.5 * h * y[:-1] + h * h / 6.0
    w_moment[1:] += 0.5 * h * y[:-1] + h * h / 3.0
    return w_area, w_moment
