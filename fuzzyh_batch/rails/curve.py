"""A rail as one u per image row, over consecutive rows."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fuzzyh_batch.rails.fit import count_true, interp, polyfit_rows


@dataclass(slots=True)
class RailCurve:
    """u of a rail on rows v0, v0+1, ... (no gaps, finite)."""

    v0: int
    u: np.ndarray
    end_margin: int = 0  # rows at the top not to report (the measurement there is unsure)
    derived_rows: int = 0  # rows at the top where this rail is hidden and follows the other one
    # The lines through its end rows (see ``at``), by (first, last + 1) image row: fitted
    # once (a finder asks ``at`` a dozen times a frame) and shared with the parts ``below``
    # cuts from it, which hold the same u on those rows (``u`` is never changed in place).
    _end_lines: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def v(self) -> np.ndarray:
        return np.arange(self.v0, self.v0 + len(self.u), dtype=np.float64)

    @property
    def top(self) -> int:
        return self.v0

    @property
    def bottom(self) -> int:
        return self.v0 + len(self.u) - 1

    @classmethod
    def from_polyline(cls, points: np.ndarray, v_min: float | None = None, v_max: float | None = None) -> "RailCurve":
        pts = np.asarray(points, dtype=np.float64)
        lo = int(np.ceil(pts[0, 1] if v_min is None else max(pts[0, 1], v_min)))
        hi = int(np.floor(pts[-1, 1] if v_max is None else min(pts[-1, 1], v_max)))
        v = np.arange(lo, hi + 1, dtype=np.float64)
        return cls(lo, interp(v, pts[:, 1], pts[:, 0]))

    @classmethod
    def line(cls, u_at_v_ref: float, slope: float, v_ref: float, v_top: int, v_bottom: int) -> "RailCurve":
        v = np.arange(v_top, v_bottom + 1, dtype=np.float64)
        return cls(v_top, u_at_v_ref + slope * (v - v_ref))

    def at(self, v: np.ndarray, end_rows: int = 12) -> np.ndarray:
        """u at rows v: interpolated inside, continued along the line of the nearest
        ``end_rows`` rows outside."""
        v = np.asarray(v, dtype=np.float64)
        n = len(self.u)
        out = interp(v, np.arange(self.v0, self.v0 + n, dtype=np.float64), self.u)
        above, below = v < self.v0, v > self.v0 + n - 1
        if count_true(above):
            out[above] = self._end_line(0, min(end_rows, n), v[above])
        if count_true(below):
            out[below] = self._end_line(max(n - end_rows, 0), n, v[below])
        return out

    def on_rows(self, first: int, stop: int, end_rows: int = 12) -> np.ndarray:
        """``at`` the rows first, first + 1, ..., stop - 1, without interpolating: on the
        curve's own rows its own u (what interpolating at its rows gives; a view, to read),
        beyond them its end lines."""
        n = len(self.u)
        lo, hi = first - self.v0, stop - self.v0
        if lo >= 0 and hi <= n:
            return self.u[lo:hi] if hi > lo else self.u[:0]
        if hi <= lo:
            return np.empty(0)
        parts = []
        if lo < 0:
            parts.append(self._end_line(0, min(end_rows, n), np.arange(first, min(stop, self.v0), dtype=np.float64)))
        if hi > 0 and lo < n:
            parts.append(self.u[max(lo, 0) : min(hi, n)])
        if hi > n:
            parts.append(self._end_line(max(n - end_rows, 0), n, np.arange(max(first, self.v0 + n), stop, dtype=np.float64)))
        return np.concatenate(parts)

    def _end_line(self, first: int, stop: int, v: np.ndarray) -> np.ndarray:
        key = (self.v0 + first, self.v0 + stop)
        line = self._end_lines.get(key)
        if line is None:
            uu = self.u[first:stop]
            if len(uu) < 2:
                line = (uu[0] if len(uu) else np.nan, None, None)
            else:
                # The curve is already a smooth fit: plain least squares continues it (u
                # against the rows from the first one).
                b, a = polyfit_rows(uu, 1)[::-1]
                line = (a, b, float(self.v0 + first))
            self._end_lines[key] = line
        a, b, v_first = line
        if b is None:
            return np.full(len(v), a)
        return a + b * (v - v_first)

    def below(self, v_top: int) -> "RailCurve | None":
        """The part on rows v_top and below (None if nothing is left)."""
        start = max(v_top - self.v0, 0)
        if start >= len(self.u):
            return None
        return RailCurve(self.v0 + start, self.u[start:], self.end_margin, max(self.derived_rows - start, 0), self._end_lines)

    def polyline(self, step: int = 1) -> np.ndarray:
        """(K, 2) points (u, v), every ``step`` rows plus the last row."""
        idx = np.arange(0, len(self.u), step)
        if idx[-1] != len(self.u) - 1:
            idx = np.append(idx, len(self.u) - 1)
        return np.stack([self.u[idx], self.v[idx]], axis=1)
