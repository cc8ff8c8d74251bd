"""A calibration from a camera model instead of surveyed rail marks.

The camera model (intrinsics, distortion, mounting) says where a straight, level track would
be in the image: rail marks are synthesised on it at the usual distances (every 50 m from 50 to
1000 m, those in view), and the named matrices are fitted to them exactly as ``calibrate``
fits surveyed marks. With a distorting lens the marks kept in the file are where the rails are
in the frames, and the matrices are fitted to the same marks undistorted (the ideal pinhole
image), so that the estimators, which undistort foot points first, are exact on such a track.

An impossible camera is a one-line CalibrationError naming the file and the key at fault.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from fuzzyh_batch.calibration.calibration import PAPER_FULL_RANGE, Calibration, calibrate
from fuzzyh_batch.calibration.camera import CameraModel
from fuzzyh_batch.calibration.marks import RailMark, RailMarks
from fuzzyh_batch.errors import CalibrationError

DEFAULT_DISTANCES_M: tuple[float, ...] = tuple(float(d) for d in range(50, 1001, 50))
DEFAULT_GAUGE_M = 1.435
# A distorted mark must come back within this of its ideal point through the undistortion.
ROUND_TRIP_PX = 1e-6


def required_distances(full_range, ranges) -> set[float]:
    """The distances whose marks the matrices need: the ends of the full range (default the
    paper's 400 and 950 m) and of the ranges asked for. Without ``ranges`` the paper's range
    matrices follow when their ends are in view (they are between 400 and 950 m)."""
    wanted = [tuple(full_range) if full_range else PAPER_FULL_RANGE] + [tuple(r) for r in ranges or ()]
    return {float(d) for pair in wanted for d in pair}


def synthesise_marks(camera: CameraModel, distances: Sequence[float], gauge_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(distances, seen, ideal, depth): image points (M, 2, 2) of the left and right rail at each
    distance through the lens and ideal, and the depth (M, 2) of the points in the camera."""
    d = np.asarray(sorted(float(x) for x in distances), dtype=np.float64)
    half = gauge_m / 2.0
    world = np.stack([np.stack([np.full_like(d, x), d, np.zeros_like(d)], axis=1) for x in (-half, half)], axis=1)
    flat = world.reshape(-1, 3)
    depth = camera.to_camera(flat)[:, 2].reshape(-1, 2)
    seen = camera.project(flat).reshape(-1, 2, 2)
    ideal = camera.project(flat, distort=False).reshape(-1, 2, 2)
    return d, seen, ideal, depth


def _inside(uv: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    w, h = size
    with np.errstate(invalid="ignore"):
        return np.isfinite(uv).all(axis=-1) & (uv[..., 0] >= -0.5) & (uv[..., 0] <= w - 0.5) & (uv[..., 1] >= -0.5) & (uv[..., 1] <= h - 0.5)


def check_camera(camera: CameraModel, where: str) -> None:
    """The checks that need no marks: the camera looks along the track, with the track's
    horizon above the bottom of the image and the image upright."""
    w, h = camera.image_size
    forward = camera.rotation[2]
    if forward[1] <= 1e-9:
        raise CalibrationError(
            f"{where}: yaw_deg/pitch_deg: the optical axis does not point along the track "
            f"(yaw {camera.yaw_deg:g}, pitch {camera.pitch_deg:g} degrees)"
        )
    if abs(camera.roll_deg) >= 90:
        raise CalibrationError(f"{where}: roll_deg: {camera.roll_deg:g} degrees turns the image upside down; |roll_deg| must be under 90")
    cx = camera.principal_point[0]
    horizon = float(camera.horizon_v(cx))
    if np.isfinite(horizon) and horizon >= h - 0.5:
        raise CalibrationError(
            f"{where}: pitch_deg: the horizon of the rail plane is at row {horizon:.0f}, below the {w}x{h} image, "
            f"so no track is in view (pitch_deg {camera.pitch_deg:g}; + = looking down)"
        )


def calibrate_camera(
    camera: CameraModel,
    *,
    source: str | Path,
    distances: Sequence[float] | None = None,
    gauge_m: float = DEFAULT_GAUGE_M,
    full_range: tuple[float, float] | None = None,
    ranges: Sequence[tuple[float, float]] | None = None,
    method: str = "ends",
    consecutive: bool = False,
) -> Calibration:
    """The calibration of a straight level track seen by ``camera``; ``source`` names the file
    the camera came from in errors. ``full_range``/``ranges``/``method``/``consecutive`` as in
    :func:`fuzzyh_batch.calibration.calibrate` (default: the paper's matrices)."""
    where = str(source)
    if not gauge_m > 0:
        raise CalibrationError(f"{where}: gauge_m must be a positive number of metres, got {gauge_m:g}")
    bad = [d for d in (distances or ()) if not (np.isfinite(d) and d > 0)]
    if bad:
        raise CalibrationError(f"{where}: mark distances must be positive numbers of metres, got {bad[0]:g}")
    check_camera(camera, where)
    needed = required_distances(full_range, ranges)
    d, seen, ideal, depth = synthesise_marks(camera, sorted(set(distances or DEFAULT_DISTANCES_M) | needed), gauge_m)
    size = camera.image_size
    back = np.full(seen.shape, np.nan)
    if camera.distorted:
        back = camera.undistort(seen.reshape(-1, 2)).reshape(seen.shape)
    for i, dist in enumerate(d):
        if dist not in needed:
            continue
        if not (depth[i] > 0).all():
            raise CalibrationError(f"{where}: the {dist:g} m mark lies behind the camera (above the horizon of the rail plane)")
        if not _inside(seen[i], size).all():
            u, v = np.nanmean(seen[i], axis=0) if np.isfinite(seen[i]).any() else (np.nan, np.nan)
            raise CalibrationError(
                f"{where}: the {dist:g} m mark falls outside the {size[0]}x{size[1]} image, at ({u:.1f}, {v:.1f}): "
                "check pitch_deg, height_m, fy and cy, or choose other ranges (--full-range, --range)"
            )
        if camera.distorted and not (np.abs(back[i] - ideal[i]) <= ROUND_TRIP_PX).all():
            raise CalibrationError(
                f"{where}: k1/k2/p1/p2/k3: the lens distortion does not invert at the {dist:g} m mark (the model folds there)"
            )
    keep = (depth > 0).all(axis=1) & _inside(seen, size).all(axis=1) & _inside(ideal, size).all(axis=1)
    if camera.distorted:
        keep &= (np.abs(back - ideal) <= ROUND_TRIP_PX).all(axis=(1, 2))

    def marks_of(points: np.ndarray) -> RailMarks:
        return RailMarks(
            image_size=size,
            gauge_m=gauge_m,
            marks=[
                RailMark(distance_m=float(dist), left=tuple(map(float, p[0])), right=tuple(map(float, p[1])))
                for dist, p, ok in zip(d, points, keep)
                if ok
            ],
        )

    fitted = calibrate(
        marks_of(ideal), full_range=full_range or PAPER_FULL_RANGE, ranges=ranges, method=method,
        consecutive=consecutive, source=source, track="straight",  # synthesised on a straight track
    )
    return Calibration(marks_of(seen), fitted.matrices, fitted.full_range_name, source=None, camera=camera)
