"""The track as a 3D surface: a centre line with piecewise constant gradients and one optional
horizontal curve, and the terrain around it at the height of the rail plane across the track.

Track coordinates (l, s, z): l across the track (metres, + = right of the centre line, rails at
-gauge/2 and +gauge/2), s the distance ALONG the centre line from the camera's cross-section
(chainage, metres, measured on the slope), z height above the track surface (vertical, metres).
The surface is level across the track (no cant); along it, the gradient of segment i is
``grade_pct/100`` = rise over horizontal run.
"""

from __future__ import annotations

import numpy as np

from fuzzyh_batch.synth.scenario import TrackModel


class Track:
    def __init__(self, model: TrackModel, far_m: float | None = None):
        self.model = model
        self.gauge_m = float(model.gauge_m)
        starts = np.array([seg.from_m for seg in model.profile], dtype=np.float64)
        grades = np.array([seg.grade_pct / 100.0 for seg in model.profile], dtype=np.float64)
        alpha = np.arctan(grades)
        self.s0 = starts
        self.k = grades
        self.cos = np.cos(alpha)
        self.sin = np.sin(alpha)
        lengths = np.diff(starts)
        self.h0 = np.concatenate([[0.0], np.cumsum(lengths * self.cos[:-1])])
        self.z0 = np.concatenate([[0.0], np.cumsum(lengths * self.sin[:-1])])
        self.curve_radius = float(model.curve.radius_m) if model.curve is not None else 0.0
        self.curve_h = float(self.h_of_s(model.curve.start_m)) if model.curve is not None else np.inf
        # the terrain ends somewhere far behind the track's end; beyond it is sky
        self.far_h = float(far_m if far_m is not None else max(6000.0, 4.0 * model.visible_length_m))

    @property
    def curved(self) -> bool:
        return self.curve_radius != 0.0

    @property
    def has_crest(self) -> bool:
        """Whether the gradient ever falls: only then can the surface hide what lies behind."""
        return bool(np.any(np.diff(self.k) < 0))

    # -- along-track profile --------------------------------------------------------------

    def _segment_of_s(self, s: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self.s0, s, side="right") - 1, 0, len(self.s0) - 1)

    def _segment_of_h(self, h: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self.h0, h, side="right") - 1, 0, len(self.h0) - 1)

    def h_of_s(self, s):
        """Horizontal arc length of the centre line at chainage s."""
        s = np.asarray(s, dtype=np.float64)
        i = self._segment_of_s(s)
        return self.h0[i] + (s - self.s0[i]) * self.cos[i]

    def z_of_s(self, s):
        s = np.asarray(s, dtype=np.float64)
        i = self._segment_of_s(s)
        return self.z0[i] + (s - self.s0[i]) * self.sin[i]

    def s_of_h(self, h):
        h = np.asarray(h, dtype=np.float64)
        i = self._segment_of_h(h)
        return self.s0[i] + (h - self.h0[i]) / self.cos[i]

    def z_of_h(self, h):
        h = np.asarray(h, dtype=np.float64)
        i = self._segment_of_h(h)
        return self.z0[i] + (h - self.h0[i]) * self.k[i]

    # -- plan view ------------------------------------------------------------------------

    def centre_and_normal(self, h):
        """Plan position (X, Y) of the centre line at horizontal arc h and its unit normal to
        the right (nx, ny)."""
        h = np.asarray(h, dtype=np.float64)
        if not self.curved:
            zeros = np.zeros_like(h)
            return zeros, h, np.ones_like(h), zeros
        R = self.curve_radius
        psi = np.maximum(h - self.curve_h, 0.0) / R
        straight = np.minimum(h, self.curve_h)
        x = R * (1.0 - np.cos(psi))
        y = straight + R * np.sin(psi)
        # beyond the curve start the heading is psi; before, 0 (then psi = 0 and x = 0)
        return x, y, np.cos(psi), -np.sin(psi)

    def tangent(self, distance) -> np.ndarray:
        """Unit direction (..., 3) of the centre line at chainage s, in the direction of
        increasing s (its heading in plan, rising with the gradient)."""
        s = np.asarray(distance, dtype=np.float64)
        _, _, nx, ny = self.centre_and_normal(self.h_of_s(s))
        k = self.k[self._segment_of_s(s)]
        d = np.stack([-ny, nx, k * np.ones_like(nx)], axis=-1)  # the normal points right of the heading
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def plan_to_track(self, X, Y):
        """Plan position -> (l, h): lateral offset and horizontal arc length of the nearest
        centre-line point."""
        X = np.asarray(X, dtype=np.float64)
        Y = np.asarray(Y, dtype=np.float64)
        if not self.curved:
            return X, Y
        R = self.curve_radius
        rx, ry = (X - R) / R, (Y - self.curve_h) / R
        psi = np.arctan2(ry, -rx)
        l_curve = R * (1.0 - np.hypot(rx, ry))
        h_curve = self.curve_h + R * psi
        in_curve = Y > self.curve_h
        return np.where(in_curve, l_curve, X), np.where(in_curve, h_curve, Y)

    # -- track <-> world ------------------------------------------------------------------

    def to_world(self, lateral, distance, height=0.0) -> np.ndarray:
        """Track coordinates (l, s, z above the surface) -> world (..., 3)."""
        lateral, distance, height = np.broadcast_arrays(
            np.asarray(lateral, dtype=np.float64), np.asarray(distance, dtype=np.float64), np.asarray(height, dtype=np.float64)
        )
        h = self.h_of_s(distance)
        x, y, nx, ny = self.centre_and_normal(h)
        return np.stack([x + lateral * nx, y + lateral * ny, self.z_of_s(distance) + height], axis=-1)

    def world_to_track(self, points) -> np.ndarray:
        """World points (..., 3) -> track coordinates (l, s, z above the surface)."""
        p = np.asarray(points, dtype=np.float64)
        l, h = self.plan_to_track(p[..., 0], p[..., 1])
        return np.stack([l, self.s_of_h(h), p[..., 2] - self.z_of_h(h)], axis=-1)

    def intersect(self, origin: np.ndarray, dirs: np.ndarray):
        """First hit of rays ``origin + t * dirs`` with the surface.

        Returns (t, l, s) arrays of the rays' shape; t is NaN where a ray misses (points up, or
        meets the surface only beyond the terrain's far end)."""
        o = np.asarray(origin, dtype=np.float64)
        d = np.asarray(dirs, dtype=np.float64)
        dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
        best = np.full(dx.shape, np.inf)
        n = len(self.s0)
        for i in range(n):
            lo = self.h0[i] if i > 0 else -np.inf
            hi = self.h0[i + 1] if i + 1 < n else np.inf
            k, z0, h0 = self.k[i], self.z0[i], self.h0[i]
            # plane of the segment with h ~ Y: exact on a straight track, a start otherwise
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (z0 + k * (o[1] - h0) - o[2]) / (dz - k * dy)
                if self.curved and k != 0.0:
                    # only rays that meet the segment's plane ahead can meet its curved surface
                    ahead = np.flatnonzero(np.isfinite(t) & (t > 0))
                    flat_t, flat_d = t.reshape(-1), d.reshape(-1, 3)
                    refined = np.full(flat_t.shape, np.nan)
                    refined[ahead] = self._refine_curved(o, flat_d[ahead], flat_t[ahead], k, z0, h0)
                    t = refined.reshape(t.shape)
                px, py = o[0] + t * dx, o[1] + t * dy
                _, h = self.plan_to_track(px, py)
                ok = (t > 0) & (h >= lo) & (h < hi) & (h <= self.far_h)
            best = np.where(ok & (t < best), t, best)
        t = np.where(np.isfinite(best), best, np.nan)
        px, py = o[0] + t * dx, o[1] + t * dy
        l, h = self.plan_to_track(px, py)
        return t, l, self.s_of_h(h)

    def _refine_curved(self, o, d, t, k, z0, h0, iterations: int = 4):
        """t where rays meet the (curved) surface of gradient k through (h0, z0): Newton on
        f(t) = z_ray(t) - z_surface(h(t)) from the plane's t (in the curve h is the curve
        start's h plus R times the angle about the curve's centre, so dh/dt is analytic). Rays
        on which it does not converge (grazing the surface near the horizon) get the first
        root along the ray, bracketed on a geometric grid and bisected."""
        t = np.array(t, dtype=np.float64, copy=True)
        dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
        for _ in range(iterations):
            h, dh = self._curved_h(o, dx, dy, t)
            t = t - (o[2] + t * dz - z0 - k * (h - h0)) / (dz - k * dh)
        h, _ = self._curved_h(o, dx, dy, t)
        scale = np.maximum(np.abs(t), 1.0) * np.sqrt(dx * dx + dy * dy + dz * dz)
        with np.errstate(invalid="ignore"):
            bad = ~(np.abs(o[2] + t * dz - z0 - k * (h - h0)) <= 1e-9 * scale)
        if bad.any():
            t[bad] = self._first_root(o, d[bad], k, z0, h0)
        return t

    def _curved_h(self, o, dx, dy, t):
        """h of the nearest centre-line point along rays at t, and dh/dt."""
        R, hc = self.curve_radius, self.curve_h
        px, py = o[0] + t * dx, o[1] + t * dy
        rx, ry = (px - R) / R, (py - hc) / R
        in_curve = py > hc
        h = np.where(in_curve, hc + R * np.arctan2(ry, -rx), py)
        dh = np.where(in_curve, (ry * dx - rx * dy) / (rx * rx + ry * ry), dy)
        return h, dh

    def _first_root(self, o, d, k, z0, h0, samples: int = 48, steps: int = 40):
        """The first t > 0 where each ray (N, 3) goes below the surface, NaN if it does not
        within the terrain: a sign change on a geometric grid of t, then bisection."""
        n = len(d)
        if n == 0:
            return np.zeros(0)
        grid = np.geomspace(0.1, 4.0 * self.far_h, samples)
        dx, dy, dz = d[:, 0:1], d[:, 1:2], d[:, 2:3]

        def f(tt):
            h, _ = self._curved_h(o, dx, dy, tt)
            return o[2] + tt * dz - z0 - k * (h - h0)

        values = f(np.broadcast_to(grid, (n, samples)))
        below = values <= 0
        first = np.argmax(below, axis=1)
        found = below[np.arange(n), first] & (first > 0)
        lo = grid[np.maximum(first - 1, 0)][:, None]
        hi = grid[first][:, None]
        for _ in range(steps):
            mid = 0.5 * (lo + hi)
            above = f(mid) > 0
            lo, hi = np.where(above, mid, lo), np.where(above, hi, mid)
        return np.where(found, 0.5 * (lo + hi)[:, 0], np.nan)
