"""Named homography matrices from rail marks, and the calibration file that holds them.

A calibration file is the rail marks file (``image_size``, ``gauge_m``, ``marks``, same schema)
plus the matrices computed from it::

    image_size: [640, 480]
    gauge_m: 1.435
    marks: [...]                     # exactly the rail marks file's list
    full_range: H400-950
    matrices:
      H400-950: {range_m: [400, 950], method: ends, marks_m: [400, 950],
                 H: [[h11, h12, h13], [h21, h22, h23], [h31, h32, 1.0]]}
      H400-600: {...}
    camera: {...}                    # optional: the camera model it was made from (calibrate-camera)
    centreline: {shape: curved, start_m: 100, curvature_per_m: 0.0005, ...}   # only on a curve

``H`` maps the track plane (x, y, 1) to the image (u, v, 1), x across the track, y = distance.
With a ``centreline`` block (marks taken on a curve, see :mod:`fuzzyh_batch.calibration.centreline`)
``H`` maps the ground plane (X, Y, 1) instead, and the centre line converts its points to the
track's (lateral, distance along the track): :meth:`NamedMatrix.world` and ``distance`` give
track coordinates either way.
With a ``camera`` block (see :mod:`fuzzyh_batch.calibration.camera`) whose lens distorts, the
marks stay where the rails are in the frames and the matrices map to the ideal (undistorted)
image: :meth:`Calibration.to_ideal` takes image points there before they meet a matrix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Sequence

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, field_validator

from fuzzyh_batch.calibration import homography
from fuzzyh_batch.calibration.camera import CameraModel
from fuzzyh_batch.calibration.centreline import Centreline, fit_curved, looks_curved
from fuzzyh_batch.calibration.marks import RailMark, RailMarks, read_yaml_model
from fuzzyh_batch.errors import CalibrationError

Method = Literal["ends", "lstsq"]
METHODS: tuple[str, ...] = ("ends", "lstsq")
# How calibrate treats the track the marks were taken on: auto = curved where the marks show a
# curve (centreline.looks_curved), else straight.
TrackShape = Literal["auto", "straight", "curved"]
TRACK_SHAPES: tuple[str, ...] = ("auto", "straight", "curved")

# The paper's baseline matrix and its five range matrices (metres).
PAPER_FULL_RANGE: tuple[float, float] = (400.0, 950.0)
PAPER_RANGES: tuple[tuple[float, float], ...] = ((400, 600), (500, 700), (600, 800), (700, 900), (800, 950))

# A foot point closer than this to a plane's horizon (pixels) counts as on it.
HORIZON_MARGIN_PX = 1e-6


def matrix_name(near: float, far: float) -> str:
    """``H400-950`` for the range 400..950 m."""
    return f"H{near:g}-{far:g}"


class NamedMatrix:
    """One named homography of a calibration, with the range of distances it was fitted on.

    ``H`` maps world (x, y, 1) to image (u, v, 1), scaled so ``H[2, 2] == 1`` (where that entry
    is numerically zero, e.g. for a perfectly level camera, it has unit norm instead).
    ``H_inv`` maps image (u, v, 1) to the track plane, scaled so ``H_inv[2, 2] == 1`` where
    possible (else unit norm): every matrix of a calibration is then scaled alike, so their
    inverses can be blended. Because that scaling may flip the sign of the homogeneous
    coordinate, ``front_sign`` (+1 or -1) is the sign of ``(H_inv @ (u, v, 1))[2]`` for image
    points of the track in front of the camera; the other sign is above the horizon.

    ``centreline`` (None on straight track): the curved centre line; then ``H`` maps the ground
    plane and :meth:`world` converts its points to track coordinates (see the module docstring).
    """

    __slots__ = ("name", "H", "H_inv", "range_m", "method", "marks_m", "front_sign", "centreline", "_horizon")

    def __init__(
        self, name: str, H, range_m: Sequence[float], method: str = "ends", marks_m: Sequence[float] = (),
        centreline: Centreline | None = None,
    ):  # fmt: skip
        h = np.asarray(H, dtype=np.float64)
        if h.shape != (3, 3) or not np.all(np.isfinite(h)):
            raise CalibrationError("H must be a 3x3 matrix of finite numbers")
        near, far = (float(r) for r in range_m)
        if not (0 < near < far):
            raise CalibrationError(f"range_m must be [near, far] with 0 < near < far, got {list(range_m)}")
        self.name = name
        self.H = homography.normalise_h33(h)
        self.H_inv = homography.inverse(self.H)
        self.range_m = (near, far)
        self.method = method
        self.marks_m = tuple(float(d) for d in marks_m)
        self.centreline = centreline
        # H_inv @ H = k * I; world points in front of the camera project with the sign of the
        # homogeneous coordinate that the range's own centre line has.
        k = (self.H_inv @ self.H)[2, 2]
        ends = homography.apply(self.H, self.to_ground([[0.0, near], [0.0, far]]))[:, 2]
        if np.sign(ends[0]) != np.sign(ends[1]) or ends[0] == 0:
            raise CalibrationError("its range ends lie on both sides of the horizon")
        self.front_sign = float(np.sign(k) * np.sign(ends[0]))
        line = self.H_inv[2]
        self._horizon = line / math.hypot(line[0], line[1]) if math.hypot(line[0], line[1]) > 0 else line

    def __repr__(self) -> str:
        return f"NamedMatrix({self.name!r}, range_m={self.range_m}, method={self.method!r})"

    @property
    def rows(self) -> tuple[float, float]:
        """Image rows (v_near, v_far) of the ends of the range on the track centre line."""
        uv = self.project([[0.0, self.range_m[0]], [0.0, self.range_m[1]]])
        return float(uv[0, 1]), float(uv[1, 1])

    @property
    def centre_m(self) -> float:
        return 0.5 * (self.range_m[0] + self.range_m[1])

    def to_ground(self, track) -> np.ndarray:
        """The plane points ``H`` maps of track points (N, 2) = (lateral, distance along the
        track): the same points on straight track, the centre line's ground points on a curve."""
        if self.centreline is None:
            return track
        return self.centreline.to_ground(track)

    def project(self, xy) -> np.ndarray:
        """Image points (N, 2) of track points (N, 2) = (x across, y along)."""
        q = homography.apply(self.H, self.to_ground(xy))
        with np.errstate(divide="ignore", invalid="ignore"):
            return q[:, :2] / q[:, 2:3]

    def horizon_offset(self, uv) -> np.ndarray:
        """Signed distance in pixels of image points from this plane's horizon: positive on the
        side of the track in front of the camera (below the horizon for an upright camera)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return self.front_sign * (uv @ self._horizon[:2] + self._horizon[2])

    def ground(self, uv) -> np.ndarray:
        """Plane points (N, 2) of image points (N, 2), as ``H_inv`` maps them; NaN rows where
        the point is at or above the horizon or maps behind the camera (y <= 0)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return _to_plane(homography.apply(self.H_inv, uv), self.horizon_offset(uv))

    def world(self, uv) -> np.ndarray:
        """Track points (N, 2) = (x across, y along the track) of image points (N, 2): the
        plane points, through the centre line on a curve (:func:`to_track`); NaN rows as
        :meth:`ground`."""
        return to_track(self.ground(uv), self.centreline)

    def distance(self, uv) -> np.ndarray:
        """Distance along the track (N,) in metres of image foot points (N, 2): the y of
        ``H_inv @ (u, v, 1)`` (on a curve, its chainage on the centre line); NaN at/above the
        horizon or behind the camera."""
        return self.world(uv)[:, 1]

    def horizon_v(self, u) -> np.ndarray:
        """Image row of the horizon of this plane at column(s) u (NaN if the horizon is vertical)."""
        u = np.asarray(u, dtype=np.float64)
        a, b, c = self._horizon
        if b == 0:
            return np.full(u.shape, np.nan)
        return -(a * u + c) / b

    def in_range(self, distance_m, tolerance_m: float = 1e-6) -> np.ndarray:
        """Whether distances lie inside this matrix's range (NaN counts as not)."""
        d = np.asarray(distance_m, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            return (d >= self.range_m[0] - tolerance_m) & (d <= self.range_m[1] + tolerance_m)

    def to_dict(self) -> dict:
        return {
            "range_m": [self.range_m[0], self.range_m[1]],
            "method": self.method,
            "marks_m": list(self.marks_m),
            "H": [[float(x) for x in row] for row in self.H],
        }


def to_track(ground: np.ndarray, centreline: Centreline | None) -> np.ndarray:
    """Track points (lateral, distance along the track) of plane points (N, 2): the points
    themselves on straight track, the nearest centre line point's offset and chainage on a
    curve. The one conversion after the matrices, for every calibrated estimator."""
    if centreline is None:
        return ground
    return centreline.to_track(ground)


def _to_plane(q: np.ndarray, horizon_offset: np.ndarray) -> np.ndarray:
    """(x, y) from homogeneous track-plane points q (N, 3); NaN rows at or above the horizon
    (offset within the margin or negative) and behind the camera (y <= 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = q[:, :2] / q[:, 2:3]
    ok = (horizon_offset > HORIZON_MARGIN_PX) & np.isfinite(xy).all(axis=1) & (xy[:, 1] > 0)
    xy[~ok] = np.nan
    return xy


class MatrixSet:
    """Several named matrices stacked, to map each image point through its own matrix in one
    vectorised pass: ``world(which, uv)`` sends point i through ``matrices[which[i]]``."""

    def __init__(self, matrices: Sequence[NamedMatrix]):
        self.matrices = list(matrices)
        if len({None if m.centreline is None else (m.centreline.start_m, m.centreline.curvature_per_m) for m in self.matrices}) > 1:
            raise CalibrationError("the matrices of a matrix set must share one centre line")
        self.centreline = self.matrices[0].centreline if self.matrices else None
        self._h_inv = np.stack([m.H_inv for m in self.matrices])
        self._lines = np.stack([m.front_sign * m._horizon for m in self.matrices])

    def __len__(self) -> int:
        return len(self.matrices)

    def world(self, which: np.ndarray, uv) -> np.ndarray:
        """Track points (N, 2); NaN rows as :meth:`NamedMatrix.world`."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        p = np.c_[uv, np.ones(len(uv))]
        which = np.asarray(which, dtype=np.intp)
        plane = _to_plane(np.einsum("nij,nj->ni", self._h_inv[which], p), (self._lines[which] * p).sum(axis=1))
        return to_track(plane, self.centreline)


@dataclass
class Calibration:
    """Rail marks plus the named matrices computed from them (full-range matrix first), and
    the camera model they came from when they came from one."""

    marks: RailMarks
    matrices: dict[str, NamedMatrix]
    full_range_name: str
    source: Path | None = field(default=None, compare=False)
    camera: CameraModel | None = None
    centreline: Centreline | None = None  # the curved centre line; None on straight track

    @property
    def image_size(self) -> tuple[int, int]:
        return self.marks.image_size

    @property
    def gauge_m(self) -> float:
        return self.marks.gauge_m

    @property
    def full_range(self) -> NamedMatrix:
        return self.matrices[self.full_range_name]

    def matrix(self, name: str | None = None) -> NamedMatrix:
        """A matrix by name (None = the full-range one); unknown names are a CalibrationError."""
        if name is None:
            return self.full_range
        try:
            return self.matrices[name]
        except KeyError:
            where = f"{self.source}: " if self.source else ""
            raise CalibrationError(
                f"{where}no matrix {name!r} in the calibration; it has: {', '.join(self.matrices)}"
            ) from None

    def range_matrices(self) -> list[NamedMatrix]:
        """The range matrices (every matrix but the full-range one), ordered by range."""
        ranged = [m for n, m in self.matrices.items() if n != self.full_range_name]
        return sorted(ranged, key=lambda m: m.range_m)

    def focal_px(self) -> float:
        """Vertical focal length in pixels: the camera model's ``fy`` where the calibration has
        one, else derived from the marks: the median over marks of
        ``gauge_px * distance_m / gauge_m`` (pinhole, square pixels, depth ~ distance)."""
        if self.camera is not None:
            return self.camera.focal[1]
        return focal_from_marks(self.marks)

    @property
    def corrects_distortion(self) -> bool:
        """Whether image points are undistorted before they meet a matrix."""
        return self.camera is not None and self.camera.distorted

    def to_ideal(self, uv) -> np.ndarray:
        """Image points (N, 2) where the matrices expect them: through the camera model's
        undistortion when its lens distorts, else as they are (the same array)."""
        if not self.corrects_distortion:
            return np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return self.camera.undistort(uv)

    def ideal_marks(self) -> RailMarks:
        """The rail marks in the image the matrices map to (see :meth:`to_ideal`)."""
        if not self.corrects_distortion or not self.marks.marks:
            return self.marks
        ideal = self.to_ideal(self.marks.image_points())
        marks = [
            RailMark(distance_m=k.distance_m, left=tuple(ideal[2 * i]), right=tuple(ideal[2 * i + 1]))
            for i, k in enumerate(self.marks.marks)
        ]
        return self.marks.model_copy(update={"marks": marks})

    def rail_gauges_by_row(self, step_m: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
        """(rows, gauges in pixels): the gauge between the two rails of the track as calibrated
        along every whole image row they cross in the image, from 1 m to the farthest mark, by the full-range
        matrix (on a curve through the centre line: its rails bend in the image, and the gauge
        along a row is not the straight-track law's). Each rail is sampled every ``step_m``
        along the track and its column interpolated at the rows."""
        far = float(self.marks.distances.max()) if self.marks.marks else self.full_range.range_m[1]
        s = np.arange(1.0, far + step_m, step_m)
        half = self.gauge_m / 2.0
        rails = [self.full_range.project(np.c_[np.full_like(s, side), s]) for side in (-half, half)]
        # rows fall with distance: np.interp wants them rising
        top = max(np.nanmin(r[:, 1]) for r in rails)
        bottom = min(np.nanmax(r[:, 1]) for r in rails)
        rows = np.arange(max(math.ceil(top), 0), min(math.floor(bottom), self.image_size[1] - 1) + 1, dtype=np.float64)
        ul, ur = (np.interp(rows, r[::-1, 1], r[::-1, 0]) for r in rails)
        return rows, ur - ul

    def to_dict(self) -> dict:
        m = self.marks
        return {
            "image_size": list(m.image_size),
            "gauge_m": float(m.gauge_m),
            "marks": [
                {"distance_m": float(k.distance_m), "left": [float(c) for c in k.left], "right": [float(c) for c in k.right]}
                for k in m.marks
            ],
            "full_range": self.full_range_name,
            "matrices": {name: mat.to_dict() for name, mat in self.matrices.items()},
            **({"camera": self.camera.to_dict()} if self.camera is not None else {}),
            **({"centreline": self.centreline.to_dict()} if self.centreline is not None else {}),
        }

    def save(self, path: str | Path) -> None:
        Path(path).write_text(yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None, width=200))


def focal_from_marks(marks: RailMarks) -> float:
    if not marks.marks:
        raise CalibrationError("no rail marks to derive the focal length from; give it (focal_px)")
    gauge_px = np.array([math.dist(k.left, k.right) for k in marks.marks])
    return float(np.median(gauge_px * marks.distances / marks.gauge_m))


# ---------------------------------------------------------------- computing the matrices


def validate_marks(marks: RailMarks) -> None:
    """The checks every calibration needs, whatever the method: at least two distances, no
    repeated distance or point, every point on the image, left rail left of the right one."""
    distances = marks.distances
    if len(np.unique(distances)) < 2:
        raise CalibrationError(f"need rail marks at two or more distances, got {len(np.unique(distances))}")
    values, counts = np.unique(distances, return_counts=True)
    if (counts > 1).any():
        raise CalibrationError(f"duplicate marks: more than one mark at {values[counts > 1][0]:g} m")
    w, h = marks.image_size
    for k in marks.marks:
        for side in ("left", "right"):
            u, v = getattr(k, side)
            # Inside the image whether pixel centres are at integers ([-0.5, w - 0.5]) or at
            # halves ([0, w]).
            if not (-0.5 <= u <= w and -0.5 <= v <= h):
                raise CalibrationError(
                    f"mark at {k.distance_m:g} m: {side} point ({u:g}, {v:g}) is outside the {w}x{h} image"
                )
        if math.dist(k.left, k.right) < homography.COLLINEAR_TOLERANCE_PX:
            raise CalibrationError(f"duplicate points: mark at {k.distance_m:g} m has the same left and right point")
        if k.left[0] > k.right[0]:
            raise CalibrationError(
                f"mark at {k.distance_m:g} m: the left rail point is right of the right rail point (swapped?)"
            )
    pts = marks.image_points()
    gap = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
    np.fill_diagonal(gap, np.inf)
    i, j = np.unravel_index(np.argmin(gap), gap.shape)
    if gap[i, j] < homography.COLLINEAR_TOLERANCE_PX:
        raise CalibrationError(f"duplicate points: {_point_label(marks, i)} and {_point_label(marks, j)} coincide")


def _point_label(marks: RailMarks, index: int) -> str:
    return f"{marks.marks[index // 2].distance_m:g} m {'left' if index % 2 == 0 else 'right'}"


def world_points(marks: RailMarks, centreline: Centreline | None = None) -> np.ndarray:
    """(2M, 2) plane points of the marks' rail points (as ``marks.image_points()``): (-+gauge/2,
    distance_m) on straight track, those track points on the centre line's ground on a curve."""
    if centreline is None:
        return marks.world_points()
    return centreline.to_ground(marks.world_points())


def fit_range(marks: RailMarks, near: float, far: float, method: str = "ends", centreline: Centreline | None = None) -> NamedMatrix:
    """The matrix for one range: from the marks at its two ends (``ends``, the paper's way) or
    from every mark inside it by least squares (``lstsq``); on a curve (``centreline``) to the
    marks' points on the ground plane."""
    name = matrix_name(near, far)
    if not near < far:
        raise CalibrationError(f"range {near:g}-{far:g} m: near must be less than far")
    try:
        if method == "ends":
            used = RailMarks(image_size=marks.image_size, gauge_m=marks.gauge_m, marks=[marks.at(near), marks.at(far)])
            labels = [_point_label(used, i) for i in range(4)]
            H = homography.fit_exact(world_points(used, centreline), used.image_points(), labels)
        elif method == "lstsq":
            inside = [k for k in marks.marks if near - 1e-6 <= k.distance_m <= far + 1e-6]
            if len({k.distance_m for k in inside}) < 2:
                raise CalibrationError(f"least squares needs marks at two or more distances inside {near:g}-{far:g} m")
            used = RailMarks(image_size=marks.image_size, gauge_m=marks.gauge_m, marks=inside)
            H = homography.fit_least_squares(world_points(used, centreline), used.image_points())
        else:
            raise CalibrationError(f"unknown method {method!r}; use one of: {', '.join(METHODS)}")
        return NamedMatrix(name, H, (near, far), method, [k.distance_m for k in used.marks], centreline)
    except CalibrationError as exc:
        raise CalibrationError(f"{name}: {exc}") from None


def consecutive_ranges(marks: RailMarks) -> list[tuple[float, float]]:
    """Every pair of consecutive mark distances, nearest first."""
    d = np.unique(marks.distances)
    return [(float(a), float(b)) for a, b in zip(d[:-1], d[1:])]


def calibrate(
    marks: RailMarks,
    full_range: tuple[float, float] | None = None,
    ranges: Sequence[tuple[float, float]] | None = None,
    method: str = "ends",
    consecutive: bool = False,
    source: str | Path | None = None,
    track: TrackShape = "auto",
) -> Calibration:
    """Compute the full-range matrix and the range matrices from rail marks.

    ``full_range`` None: the paper's 400-950 m if there are marks at both ends, else the
    nearest to the farthest mark. ``ranges`` None: the paper's five ranges if there are marks at
    all their ends, else none. ``consecutive`` adds a matrix for every pair of consecutive marks.
    ``source`` (the marks file) prefixes error messages. ``track``: ``straight`` takes the
    marks as points of a straight track (the paper's way); ``curved`` fits a centre line
    (straight, then an arc) jointly with the ground plane first and fits every matrix to the
    marks' ground points (:func:`fit_centreline`); ``auto`` is ``curved`` where the marks show a
    curve (:func:`fuzzyh_batch.calibration.centreline.looks_curved`), else ``straight``.
    """
    try:
        if track not in TRACK_SHAPES:
            raise CalibrationError(f"unknown track shape {track!r}; use one of: {', '.join(TRACK_SHAPES)}")
        validate_marks(marks)
        marks = marks.sorted()
        centreline = None
        if track == "curved" or (track == "auto" and looks_curved(marks)):
            centreline = fit_centreline(marks)
        have = set(marks.distances.tolist())
        if full_range is None:
            full_range = PAPER_FULL_RANGE if set(PAPER_FULL_RANGE) <= have else (min(have), max(have))
        if ranges is None:
            ranges = [r for r in PAPER_RANGES] if all(set(r) <= have for r in PAPER_RANGES) else []
        wanted = [tuple(map(float, full_range))] + [tuple(map(float, r)) for r in ranges]
        if consecutive:
            wanted += consecutive_ranges(marks)
        matrices: dict[str, NamedMatrix] = {}
        for near, far in wanted:
            name = matrix_name(near, far)
            if name not in matrices:
                matrices[name] = fit_range(marks, near, far, method, centreline)
    except CalibrationError as exc:
        if source is None:
            raise
        raise CalibrationError(f"{source}: {exc}") from None
    return Calibration(marks, matrices, matrix_name(*wanted[0]), centreline=centreline)


def fit_centreline(marks: RailMarks) -> Centreline:
    """The curved centre line of sorted, valid marks (:func:`fit_curved`), started from the
    straight fit of the two nearest marks (else of them all)."""
    near = marks.model_copy(update={"marks": marks.marks[:2]})
    try:
        start = homography.fit_exact(near.world_points(), near.image_points(), [_point_label(near, i) for i in range(4)])
    except CalibrationError:
        start = homography.fit_least_squares(marks.world_points(), marks.image_points())
    return fit_curved(marks, start)[1]


# ---------------------------------------------------------------- the calibration file


class _MatrixEntry(BaseModel):
    model_config = ConfigDict(extra="forbid")

    range_m: tuple[float, float] = Field(description="near and far distance of the range, metres")
    H: list[list[float]] = Field(description="3x3 track plane -> image homography")
    method: Method = "ends"
    marks_m: list[float] = Field(default_factory=list, description="distances of the marks it was fitted on, metres")

    @field_validator("H")
    @classmethod
    def _three_by_three(cls, h):
        if len(h) != 3 or any(len(row) != 3 for row in h) or not all(math.isfinite(x) for row in h for x in row):
            raise ValueError("must be a 3x3 matrix of finite numbers")
        return h


class _CentrelineEntry(BaseModel):
    model_config = ConfigDict(extra="forbid")

    shape: Literal["curved"] = Field("curved", description="straight to start_m, then a circular arc")
    start_m: float = Field(ge=0, description="distance along the track where the arc begins, metres")
    curvature_per_m: float = Field(description="1 / radius of the arc, per metre (+ = turning right); not zero")
    radius_m: float | None = Field(None, description="1 / curvature_per_m, metres (written for the reader; not read)")
    fit_rms_px: float | None = Field(None, ge=0, description="RMS reprojection error of the marks on the fitted centre line, pixels")


class _CalibrationFile(BaseModel):
    model_config = ConfigDict(extra="forbid")

    image_size: tuple[int, int]
    gauge_m: float = Field(1.435, gt=0)
    marks: list[RailMark]
    full_range: str | None = None
    matrices: dict[str, _MatrixEntry]
    camera: CameraModel | None = None
    centreline: _CentrelineEntry | None = None


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration file; any problem is a one-line CalibrationError naming the file and key."""
    path = Path(path)
    parsed = read_yaml_model(path, _CalibrationFile, "calibration", "image_size, gauge_m, marks and matrices")
    if not parsed.matrices:
        raise CalibrationError(f"{path}: matrices: the calibration has no matrix")
    marks = RailMarks(image_size=parsed.image_size, gauge_m=parsed.gauge_m, marks=parsed.marks)
    try:
        if marks.marks:  # a file may give matrices only (e.g. from a camera model), no marks
            validate_marks(marks)
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: marks: {exc}") from None
    centreline = None
    if parsed.centreline is not None:
        c = parsed.centreline
        try:
            centreline = Centreline(c.start_m, c.curvature_per_m, c.fit_rms_px)
        except CalibrationError as exc:
            raise CalibrationError(f"{path}: {exc}") from None
    matrices = {}
    for name, entry in parsed.matrices.items():
        try:
            matrices[name] = NamedMatrix(name, entry.H, entry.range_m, entry.method, entry.marks_m, centreline)
        except CalibrationError as exc:
            raise CalibrationError(f"{path}: matrices.{name}: {exc}") from None
    full = parsed.full_range or next(iter(matrices))
    if full not in matrices:
        raise CalibrationError(f"{path}: full_range: no matrix named {full!r}; matrices: {', '.join(matrices)}")
    # Full-range matrix first, then the others in file order.
    matrices = {full: matrices[full], **{n: m for n, m in matrices.items() if n != full}}
    return Calibration(marks, matrices, full, source=path, camera=parsed.camera, centreline=centreline)
