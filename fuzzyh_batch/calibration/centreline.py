"""The track's centre line on the ground plane, for marks taken on a curve.

On straight track the calibration's plane coordinates are the track's own: x across, y the
distance along it. On a curve they cannot be: the rails bend on a flat ground plane, and a
homography maps that plane, not the unrolled track. Then the calibration keeps

* the **ground plane** (X, Y), metres: origin at the centre line's point at chainage 0 (the
  camera's cross-section), Y along the track's heading there, X to the right; every matrix maps
  it to the image;
* the **centre line** on it (:class:`Centreline`): straight from chainage 0 to ``start_m``,
  then a circular arc of signed curvature ``curvature_per_m`` (1 / radius, + = turning right).

A track point (lateral l, chainage s) is the centre line's point at arc length s moved l
along its normal to the right; a ground point's track coordinates are those of the nearest
centre line point (:meth:`Centreline.to_track`): the one conversion every calibrated estimator
applies after its matrix. See docs/calibration.md ("Curved track") for the model, its fit
(:func:`fit_curved`) and the test that tells a curve from a straight track
(:func:`centre_departure_px`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from fuzzyh_batch.calibration import homography
from fuzzyh_batch.errors import CalibrationError

# Marks whose centre points leave the best straight image line by more than this (pixels)
# are on a curve: a clicked or detected rail point is good to a few tenths of a pixel, and on
# straight track (any grade, any camera in the synthetic scenarios) they leave it by < 0.001 px.
CURVE_TEST_PX = 1.0
# Marks a curved fit needs: 10 unknowns (8 of the homography, the curve's start and
# curvature), 4 equations per mark; three distances also make the bend measurable at all.
CURVED_MIN_DISTANCES = 3
# A fitted centre line whose marks are reprojected worse than this (RMS, pixels) is no fit.
CURVED_MAX_RMS_PX = 2.0


class Centreline:
    """Straight from chainage 0 to ``start_m``, then an arc of curvature ``curvature_per_m``
    (non-zero; + turns right), on the ground plane of the module docstring."""

    __slots__ = ("start_m", "curvature_per_m", "rms_px")

    def __init__(self, start_m: float, curvature_per_m: float, rms_px: float | None = None):
        if not (math.isfinite(start_m) and start_m >= 0):
            raise CalibrationError(f"centreline: start_m must be a finite number >= 0, got {start_m!r}")
        if not (math.isfinite(curvature_per_m) and curvature_per_m != 0):
            raise CalibrationError(f"centreline: curvature_per_m must be a finite non-zero number, got {curvature_per_m!r}")
        self.start_m = float(start_m)
        self.curvature_per_m = float(curvature_per_m)
        self.rms_px = None if rms_px is None else float(rms_px)

    def __repr__(self) -> str:
        return f"Centreline(start_m={self.start_m:g}, radius_m={self.radius_m:g})"

    def __eq__(self, other) -> bool:
        return isinstance(other, Centreline) and (self.start_m, self.curvature_per_m) == (other.start_m, other.curvature_per_m)

    @property
    def radius_m(self) -> float:
        """Signed radius, metres (+ = right-hand curve)."""
        return 1.0 / self.curvature_per_m

    def to_ground(self, track) -> np.ndarray:
        """Ground points (N, 2) = (X, Y) of track points (N, 2) = (lateral, chainage)."""
        return _to_ground(np.asarray(track, dtype=np.float64).reshape(-1, 2), self.start_m, self.curvature_per_m)

    def to_track(self, ground) -> np.ndarray:
        """Track points (N, 2) = (lateral, chainage) of ground points (N, 2): the offset from
        and arc length to the nearest centre line point; NaN rows stay NaN."""
        ground = np.asarray(ground, dtype=np.float64).reshape(-1, 2)
        x, y = ground[:, 0], ground[:, 1]
        k, s0 = self.curvature_per_m, self.start_m
        r = 1.0 / k
        sign = 1.0 if k > 0 else -1.0
        dx, dy = x - r, y - s0  # from the arc's centre (r, s0)
        with np.errstate(invalid="ignore"):
            psi = np.arctan2(sign * dy, -sign * dx)
            on_arc = dy > 0  # beyond the curve start's cross-section (the line Y = s0)
        lateral = np.where(on_arc, r - sign * np.hypot(dx, dy), x)
        chainage = np.where(on_arc, s0 + psi / k, y)
        return np.stack([lateral, chainage], axis=1)

    def to_dict(self) -> dict:
        out = {"shape": "curved", "start_m": self.start_m, "curvature_per_m": self.curvature_per_m, "radius_m": self.radius_m}
        if self.rms_px is not None:
            out["fit_rms_px"] = self.rms_px
        return out


def _to_ground(track: np.ndarray, start_m: float, k: float) -> np.ndarray:
    """(X, Y) of (lateral, chainage) rows on the centre line straight to start_m, then of
    curvature k (0: straight throughout)."""
    if k == 0:
        return track.copy()
    lateral, s = track[:, 0], track[:, 1]
    psi = k * np.maximum(s - start_m, 0.0)  # heading, radians (+ = right)
    cos, sin = np.cos(psi), np.sin(psi)
    # centre: (R (1 - cos psi), min(s, s0) + R sin psi), written without R for small k
    x = 2.0 * np.sin(0.5 * psi) ** 2 / k + lateral * cos
    y = np.minimum(s, start_m) + sin / k - lateral * sin
    return np.stack([x, y], axis=1)


def mark_centres(marks) -> np.ndarray:
    """(M, 2) image midpoints of each mark's two rail points."""
    return marks.image_points().reshape(-1, 2, 2).mean(axis=1)


def centre_departure_px(marks) -> float:
    """Largest distance (pixels) of the marks' centre points from the straight image line
    fitted through them (total least squares). A homography maps lines to lines, so on a
    straight track, whatever the grade or the camera, the centre points lie on one image line
    (to within their pixel noise); on a curve they lie on a conic. NaN with fewer than three
    distances (two points always lie on a line)."""
    centres = mark_centres(marks)
    if len(np.unique(marks.distances)) < CURVED_MIN_DISTANCES:
        return math.nan
    spread = centres - centres.mean(axis=0)
    normal = np.linalg.svd(spread, full_matrices=False)[2][-1]
    return float(np.abs(spread @ normal).max())


def looks_curved(marks) -> bool:
    """Whether the marks show a curved track (see :func:`centre_departure_px`)."""
    departure = centre_departure_px(marks)
    return math.isfinite(departure) and departure > CURVE_TEST_PX


def _similarity(points: np.ndarray) -> np.ndarray:
    """3x3 shift-and-scale taking points to mean 0 and RMS distance sqrt 2 (conditioning)."""
    centre = points.mean(axis=0)
    spread = np.sqrt(((points - centre) ** 2).sum(axis=1).mean()) or 1.0
    s = math.sqrt(2.0) / spread
    return np.array([[s, 0.0, -s * centre[0]], [0.0, s, -s * centre[1]], [0.0, 0.0, 1.0]])


def _project(h: np.ndarray, xy: np.ndarray) -> np.ndarray:
    q = homography.apply(h, xy)
    return q[:, :2] / q[:, 2:3]


def fit_curved(marks, initial_h: np.ndarray) -> tuple[np.ndarray, Centreline]:
    """The ground plane -> image homography and the centre line that best explain the marks
    (least squares on the reprojection error of every rail point, pixels): the rail points at
    (-+gauge/2, distance_m) of the centre line, through the homography. ``initial_h`` is a
    ground -> image homography to start from (the straight fit of the nearest marks: right
    where the track is still straight). Several starts (the curve beginning at the camera and
    at each mark but the last) and the lowest cost wins: the curve's start enters the residuals
    only through where the bend begins, a shallow minimum to find from one guess.
    Raises CalibrationError where no start fits the marks to CURVED_MAX_RMS_PX."""
    marks = marks.sorted()
    distances = marks.distances
    if len(np.unique(distances)) < CURVED_MIN_DISTANCES:
        raise CalibrationError(f"a curved track needs rail marks at {CURVED_MIN_DISTANCES} or more distances, got {len(distances)}")
    image = marks.image_points()
    track = marks.world_points()  # (lateral, chainage) of every rail point
    far = float(distances.max())
    # normalised coordinates: image points to mean 0 / RMS sqrt 2, ground metres / far
    t_img = _similarity(image)
    img_n = image @ t_img[:2, :2].T + t_img[:2, 2]
    world_scale = np.diag([far, far, 1.0])
    g0 = t_img @ np.asarray(initial_h, dtype=np.float64) @ world_scale
    g0 = g0 / np.linalg.norm(g0)
    fixed = int(np.argmax(np.abs(g0)))  # the homography's scale: its largest entry stays put
    free = [i for i in range(9) if i != fixed]

    def unpack(p):
        g = g0.ravel().copy()
        g[free] = p[:8]
        return g.reshape(3, 3)

    def residuals(p):
        return (_project(unpack(p), _to_ground(track, p[8] * far, p[9] / far) / far) - img_n).ravel()

    # initial curvature for each start: the nearest marks' plane puts the centre points at
    # X ~ k (s - s0)^2 / 2 beyond s0 (small angles), one linear least squares per start
    inv = np.linalg.inv(initial_h)
    q = np.c_[mark_centres(marks), np.ones(len(distances))] @ inv.T
    lateral = q[:, 0] / q[:, 2]
    best = None
    for start in [0.0, *distances[:-1]]:
        reach = 0.5 * np.maximum(distances - start, 0.0) ** 2
        k0 = float(reach @ lateral / (reach @ reach)) if reach @ reach > 0 else 0.0
        if not (math.isfinite(k0) and k0 != 0.0):
            k0 = 1e-4
        lower = np.r_[np.full(8, -np.inf), 0.0, -np.inf]
        upper = np.r_[np.full(8, np.inf), distances[-2] / far, np.inf]
        # a start on a bound can stall the trust region there: a thousandth inside
        p0 = np.r_[np.delete(g0.ravel(), fixed), np.clip(start / far, 1e-3, upper[8] - 1e-3), k0 * far]
        try:
            got = least_squares(residuals, p0, bounds=(lower, upper), x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12)
        except ValueError:  # a start whose curvature is out of reach of the bounds' interior
            continue
        if np.isfinite(got.cost) and got.x[9] != 0 and (best is None or got.cost < best.cost):
            best = got
    if best is None:
        raise CalibrationError("the curved-track fit failed: no centre line fits the marks")
    line = Centreline(best.x[8] * far, best.x[9] / far)
    h = np.linalg.inv(t_img) @ unpack(best.x) @ np.linalg.inv(world_scale)
    # RMS over the rail points, back in pixels
    line.rms_px = float(np.sqrt(np.mean(np.sum((_project(h, line.to_ground(track)) - image) ** 2, axis=1))))
    if not line.rms_px <= CURVED_MAX_RMS_PX:
        raise CalibrationError(
            f"the curved-track fit leaves the marks {line.rms_px:.2f} px RMS off (more than {CURVED_MAX_RMS_PX:g}): "
            "they fit no straight-then-arc centre line"
        )
    return h / h[2, 2] if abs(h[2, 2]) > 1e-9 * np.linalg.norm(h) else h, line
