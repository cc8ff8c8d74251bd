"""A model of the track ahead, fitted to the rails found so far: to search for them where they
go on, across stretches where they are hidden (people on the track, posts), and to continue
the track beyond where they are found (marked as extrapolated).

On the track plane a rail pair is two parallel curves ``gauge_m`` apart. The model is

    x_c(y) = c0 + c1 y + c2 y^2            centre line (straight, turning, or on a curve)
    w(y)   = w0 + w1 y                      apparent distance between the rails

with ``y`` the distance along the plane (scaled by the farthest fitted distance). On the
plane itself ``w = gauge_m``; a track that climbs or falls away from the plane, or a camera
that pitched since the plane was set up, makes the rails look wider or narrower apart
farther out, and that is what ``w1`` takes up. The rails are ``x_c -+ w / 2``, mapped to the
image through the plane's homography.

The plane (:class:`GroundMap`) is the calibration's where one is given and the found rails
lie on it; otherwise it is the plane the found rails themselves span near their far end:
there the gauge in pixels is a straight line in the image row, ``g(v) = a + b v`` (it goes
as 1 / distance, as the row does), which fixes a plane up to scale:
``x = G (u - u0) / g(v)``, ``y = G / g(v)``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from fuzzyh_batch.calibration import RailMarks
from fuzzyh_batch.calibration.homography import fit_least_squares
from fuzzyh_batch.errors import CalibrationError
from fuzzyh_batch.rails.fit import count_true, gradient, interp, lstsq, median, polyval, polyval_at, robust_line

MIN_FIT_ROWS = 10  # rows of found rails a model needs
MAX_SLOPE = 30.0  # |du/dv| of a model rail beyond which the track is not extrapolated
CENTRE_DEGREE = 2
WIDTH_DEGREE = 1


class GroundMap:
    """A homography between the track plane (x across, y along) and the image."""

    def __init__(self, to_image: np.ndarray):
        self.H = np.asarray(to_image, dtype=np.float64)
        self.H_inv = np.linalg.inv(self.H)
        # The homogeneous scale of an image point is 1 / (that of its plane point): its sign
        # is the same for every point in front of the camera, e.g. the plane's (0, 1).
        self._front = float(np.sign((self.H @ np.array([0.0, 1.0, 1.0]))[2])) or 1.0

    @classmethod
    def from_marks(cls, marks: RailMarks) -> "GroundMap | None":
        """The plane through the calibration marks (least squares over all of them)."""
        if len(marks.marks) < 2:
            return None
        try:
            return cls(fit_least_squares(marks.world_points(), marks.image_points()))
        except CalibrationError:
            return None

    @classmethod
    def from_rails(cls, v: np.ndarray, ul: np.ndarray, ur: np.ndarray, gauge_m: float) -> "GroundMap | None":
        """The plane the rails span on rows v (both rails known there): the gauge in pixels
        as a line in the row, and the centre line's u where that line reaches zero."""
        ok = np.isfinite(ul) & np.isfinite(ur)
        n_ok = count_true(ok)
        if n_ok < MIN_FIT_ROWS:
            return None
        g, uc = ur - ul, 0.5 * (ul + ur)
        if n_ok < len(ok):  # all finite (the usual case): as they are
            v, g, uc = v[ok], g[ok], uc[ok]
        line = robust_line(v, g, min_points=MIN_FIT_ROWS)
        if line is None or line[1] <= 1e-6:  # the gauge must grow down the image
            return None
        a, b = line
        centre = robust_line(g, uc, min_points=MIN_FIT_ROWS)
        u0 = centre[0] if centre is not None else float(median(uc))
        # (x, y, 1) ~ (G (u - u0), G, a + b v)
        to_plane = np.array([[gauge_m, 0.0, -gauge_m * u0], [0.0, 0.0, gauge_m], [0.0, b, a]])
        return cls(np.linalg.inv(to_plane))

    def to_plane(self, u, v) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, w): plane coordinates of image points, and the homogeneous scale (> 0 for
        points in front of the camera, on the plane's side of its horizon)."""
        q = _homogeneous(u, v) @ self.H_inv.T
        with np.errstate(divide="ignore", invalid="ignore"):
            return q[..., 0] / q[..., 2], q[..., 1] / q[..., 2], q[..., 2] * self._front

    def to_image(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        q = _homogeneous(x, y) @ self.H.T
        with np.errstate(divide="ignore", invalid="ignore"):
            return q[..., 0] / q[..., 2], q[..., 1] / q[..., 2]


def _homogeneous(x, y) -> np.ndarray:
    """(..., 3) points (x, y, 1), as np.stack([x, y, ones], axis=-1) builds them, cheaper."""
    x = np.asarray(x, np.float64)
    q = np.empty(x.shape + (3,))
    q[..., 0] = x
    q[..., 1] = y
    q[..., 2] = 1.0
    return q


@dataclass(slots=True)
class TrackModel:
    """Centre line and width of the track on a plane (see the module docstring)."""

    ground: GroundMap
    centre: np.ndarray  # polynomial in y / y_ref (np.polyval order)
    width: np.ndarray
    y_ref: float
    gauge_m: float

    @classmethod
    def fit(
        cls,
        ground: GroundMap,
        v: np.ndarray,
        ul: np.ndarray,
        ur: np.ndarray,
        gauge_px: np.ndarray,
        gauge_m: float,
        reject_px: float = 0.6,
    ) -> "TrackModel | None":
        """Least squares fit to rail points on rows v (NaN where a rail was not found there),
        each weighted by its precision on the plane (a pixel is ``gauge_m / gauge_px`` metres
        across); points farther than ``reject_px`` (or 3 robust deviations) from a first fit
        are dropped and the fit repeated. None with too few points or where the rails are not
        in front of the plane's camera."""
        # The left rail's points, then the right one's.
        usable = np.isfinite(gauge_px) & (gauge_px > 0)
        ok_l, ok_r = np.isfinite(ul) & usable, np.isfinite(ur) & usable
        n_left = count_true(ok_l)
        side = np.empty(n_left + count_true(ok_r))
        side[:n_left], side[n_left:] = -1.0, 1.0
        u = np.concatenate((ul[ok_l], ur[ok_r]))
        vv = np.concatenate((v[ok_l], v[ok_r]))
        g = np.concatenate((gauge_px[ok_l], gauge_px[ok_r]))
        if len(u) < MIN_FIT_ROWS:
            return None
        x, y, front = ground.to_plane(u, vv)
        ok = np.isfinite(x) & np.isfinite(y) & (front > 0) & (y > 0)
        if count_true(ok) < MIN_FIT_ROWS:
            return None
        side, u, vv, g, x, y = side[ok], u[ok], vv[ok], g[ok], x[ok], y[ok]
        y_ref = float(np.maximum.reduce(y, axis=None))  # y.max(), without its wrapper (and likewise t's)
        t = y / y_ref
        span = float(np.maximum.reduce(t, axis=None) / max(np.minimum.reduce(t, axis=None), 1e-9))
        dc = CENTRE_DEGREE if span >= 1.5 else 1
        dw = WIDTH_DEGREE if span >= 1.3 else 0
        # Columns: centre terms, then width terms (times -+1/2 by side): powers t^k, k down
        # to 0 (t^2 as t * t, t^1 as t, t^0 as 1: what t**k gives).
        design = np.empty((len(t), dc + dw + 2))
        half_side = 0.5 * side
        for col, k in enumerate(range(dc, -1, -1)):
            design[:, col] = t * t if k == 2 else t if k == 1 else 1.0
        for col, k in enumerate(range(dw, -1, -1), start=dc + 1):
            design[:, col] = half_side * t if k == 1 else half_side
        px_per_m = g / gauge_m  # pixels per metre across the track at each point
        keep = None  # every point, in the first pass
        coef = None
        for _ in range(3):
            if keep is None:
                coef = lstsq(design * px_per_m[:, None], x * px_per_m)
            else:
                if count_true(keep) < MIN_FIT_ROWS:
                    return None
                wts = px_per_m[keep]
                coef = lstsq(design[keep] * wts[:, None], x[keep] * wts)
            if _ == 2:
                break  # the last pass: its points are not tested again
            resid = np.abs(design @ coef - x) * px_per_m  # pixels
            limit = max(reject_px, 3.0 * 1.4826 * float(median(resid if keep is None else resid[keep])))
            new = resid <= limit
            unchanged = count_true(new) == len(new) if keep is None else not count_true(new != keep)
            if unchanged:
                break
            keep = new
        centre, width = coef[: dc + 1], coef[dc + 1 :]
        if polyval_at(width, 1.0) <= 0:
            return None
        return cls(ground, centre, width, y_ref, gauge_m)

    def plane_rails(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Plane x of the left and right rail at y = t * y_ref, and the width there."""
        c = polyval(self.centre, t)
        w = polyval(self.width, t)
        return c - 0.5 * w, c + 0.5 * w, w

    def rails_on_rows(
        self, v: np.ndarray, t_max: float = 3.0, t_min: float = 1e-3, samples: int = 2000
    ) -> tuple[np.ndarray, np.ndarray]:
        """u of the left and right model rail on image rows v, for distances from ``t_min``
        up to ``t_max`` times the farthest fitted one (NaN on rows the model does not reach,
        e.g. above its vanishing point, or where the width would fall to nothing), through
        ``samples`` points spaced evenly in log distance."""
        v = np.asarray(v, dtype=np.float64)
        t = _log_spaced(t_min, t_max, samples)
        xl, xr, w = self.plane_rails(t)
        ok = w > 0
        y = t[ok] * self.y_ref
        out = []
        # Both rails mapped in one go (one product per rail, as one at a time).
        xs = np.empty((2, count_true(ok)))
        xs[0], xs[1] = xl[ok], xr[ok]
        us, vvs = self.ground.to_image(xs, y)
        for u, vv in zip(us, vvs):
            good = np.isfinite(u) & np.isfinite(vv)
            u, vv = u[good], vv[good]
            # The part of the curve where the row keeps rising (decreasing v) with distance,
            # from the near end: beyond a turn of the row the curve is behind the camera.
            if len(vv) < 2:
                out.append(np.full(len(v), np.nan))
                continue
            falling = (vv[1:] - vv[:-1] >= 0).nonzero()[0]  # np.diff
            stop = int(falling[0]) + 1 if falling.size else len(vv)
            u, vv = u[:stop], vv[:stop]
            # Rows strictly falling with distance up to ``stop``: ascending, they are reversed.
            res = interp(v, vv[::-1], u[::-1])
            res[(v < vv[-1]) | (v > vv[0])] = np.nan
            out.append(res)
        return out[0], out[1]


@functools.lru_cache(maxsize=16)
def _log_spaced(t_min: float, t_max: float, samples: int) -> np.ndarray:
    """np.geomspace, computed once per range (the same few ranges every frame)."""
    t = np.geomspace(t_min, t_max, samples)
    t.flags.writeable = False
    return t


# How far beyond the farthest fitted distance the track is extrapolated: a camera 2-3 m high
# sees the track found to 200-300 m on a curve, and people stand on it at 1 km.
EXTRAPOLATE_REACH = 8.0
# The part of the found rails the model is fitted to: where the gauge is at most this times its
# top value (on approach-hilly, 10 rather than 3 puts people beyond 600 m on the track in 98 %
# of frames rather than 93 %: the longer lever pins the curve's bend down).
FAR_PART = 10.0
WIDTH_RANGE = (0.7, 1.4)  # a plane whose fitted width strays beyond this (x gauge) is not the rails' plane


def fit_far_models(
    v: np.ndarray,
    ul: np.ndarray,
    ur: np.ndarray,
    gauge_m: float,
    ground: GroundMap | None,
    far_parts: tuple[float, ...],
) -> list[TrackModel | None]:
    """The track models fitted to the far parts of found rails (where the gauge is at most
    ``far_parts`` times its top value, or 12 px more), on one plane: rows v (ascending), u of each
    rail there (NaN where that rail was not found). On the plane the rails span themselves
    (its gauge line fitted on every row where both are found: the near rows pin the
    horizon down), else on the calibration's plane (``ground``) where the rails lie on it.

    The rails' own plane comes first: on a moving train the camera pitches against its
    calibration and the track climbs or turns away from where the marks were taken, and
    a horizon a fraction of a pixel off is many metres of distance far away (on a frame of
    ``approach-hilly`` found to 300 m, the calibration's plane put the extrapolated track
    13 px off at 600 m and 50 px at 1200 m, the rails' own within 2 px)."""
    both = np.isfinite(ul) & np.isfinite(ur) & (ur > ul)
    if count_true(both) < MIN_FIT_ROWS:
        return [None] * len(far_parts)
    gauge = interp(v, v[both], (ur - ul)[both])  # across a hidden rail: from the rows around
    top_gauge = float(gauge[both.nonzero()[0][0]])
    own = GroundMap.from_rails(v[both], ul[both], ur[both], gauge_m)
    models = []
    either = np.isfinite(ul) | np.isfinite(ur)
    for far_part in far_parts:
        far = (gauge <= max(far_part * top_gauge, top_gauge + 12.0)) & either
        if count_true(far & both) < MIN_FIT_ROWS:  # a short far part: the top rows where both are known
            far = np.zeros(len(v), dtype=bool)
            far[both.nonzero()[0][: 2 * MIN_FIT_ROWS]] = True
            far[: far.nonzero()[0][-1]] = True
        fv, fl, fr, fg = v[far], ul[far], ur[far], gauge[far]
        model = TrackModel.fit(own, fv, fl, fr, fg, gauge_m) if own is not None else None
        if model is None and ground is not None:
            model = TrackModel.fit(ground, fv, fl, fr, fg, gauge_m)
            if model is not None and not WIDTH_RANGE[0] <= np.polyval(model.width, 1.0) / gauge_m <= WIDTH_RANGE[1]:
                model = None
        models.append(model)
    return models


def extrapolate(
    model: TrackModel, v_top: float, u_top: tuple[float, float], to_gauge_px: float, reach: float = EXTRAPOLATE_REACH, step: float = 0.5
) -> tuple[np.ndarray, np.ndarray] | None:
    """Polylines (K, 2) of both rails above row ``v_top`` (the found top, where the rails are
    at ``u_top``): the model's rails, shifted to meet the found ones there, on rows ``step``
    apart up to where they are ``to_gauge_px`` apart, at most ``reach`` times as far as the
    farthest distance the model was fitted on. None when the model gives no rows above."""
    rows = np.arange(v_top, -1.0, -step)
    # Only beyond the found top (about the farthest fitted distance, t = 1) is needed.
    ml, mr = model.rails_on_rows(rows, t_max=reach, t_min=0.5, samples=400)
    if not (np.isfinite(ml[0]) and np.isfinite(mr[0])):
        return None
    both = np.empty((2, len(rows)))
    np.add(ml, u_top[0] - ml[0], out=both[0])
    np.add(mr, u_top[1] - mr[0], out=both[1])
    ml, mr = both
    ok = np.isfinite(ml) & np.isfinite(mr) & (mr - ml >= to_gauge_px)
    if len(rows) > 1:
        # Where a curve turns the rails flatter than MAX_SLOPE px per row, a fraction of a
        # row (a foot point's precision) spans the whole track and then some: no farther.
        with np.errstate(invalid="ignore"):
            flat = np.abs(gradient(both, step=step)) > MAX_SLOPE  # both rails' at once
        ok &= ~(flat[0] | flat[1])
    stop = (~ok).nonzero()[0]
    n = int(stop[0]) if stop.size else len(rows)
    if n < 2:
        return None
    rows, ml, mr = rows[:n][::-1], ml[:n][::-1], mr[:n][::-1]
    return points(ml, rows), points(mr, rows)


def points(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(K, 2) points (u, v), as np.stack([u, v], axis=1) builds them, cheaper."""
    out = np.empty((len(u), 2))
    out[:, 0] = u
    out[:, 1] = v
    return out
