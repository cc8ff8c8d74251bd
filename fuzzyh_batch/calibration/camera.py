"""A camera model: pinhole intrinsics, OpenCV lens distortion and the mounting over the track.

The camera file (``calibrate-camera CAMERA``) and the ``camera:`` block of a calibration file
are one schema, :class:`CameraModel`::

    image_size: [640, 480]
    fx: 5000            # focal lengths, pixels (fy default fx)
    cx: 319.5           # principal point, pixels (default the image centre, (width-1)/2)
    cy: 239.5
    k1: 0.0             # distortion, OpenCV's order k1 k2 p1 p2 k3 (default 0)
    height_m: 3.5       # optical centre above the rail plane, metres
    pitch_deg: 2.0      # + = looking down
    roll_deg: 0.0       # + = clockwise as seen from behind the camera
    yaw_deg: 0.0        # + = looking right of the track direction
    lateral_m: 0.0      # + = right of the track centre line, metres

Axes and angles are the scenario generator's (``fuzzyh_batch.synth``), so a scenario's camera
block gives the same camera: world X right across the track at the camera, Y forward along the
track, Z up, origin on the track centre line in the rail plane at the camera's cross-section;
camera axes x right, y down, z forward (OpenCV's); image pixel centres at integer (u, v).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

DISTORTION_KEYS = ("k1", "k2", "p1", "p2", "k3")
MOUNTING_KEYS = ("height_m", "pitch_deg", "roll_deg", "yaw_deg", "lateral_m")
# Newton steps of the undistortion, and the residual (normalised image units) above which a
# point is taken to lie where the lens model does not invert (NaN).
UNDISTORT_STEPS = 30
UNDISTORT_TOLERANCE = 1e-12


def rotation_world_to_camera(pitch_deg: float, yaw_deg: float, roll_deg: float) -> np.ndarray:
    """Rows are the camera's x (right), y (down) and z (forward) axes in world coordinates.

    Yaw turns the optical axis right from +Y, pitch tilts it down, roll turns the image
    about the optical axis (clockwise as seen from behind the camera)."""
    yaw, pitch, roll = (math.radians(a) for a in (yaw_deg, pitch_deg, roll_deg))
    forward = np.array([math.sin(yaw) * math.cos(pitch), math.cos(yaw) * math.cos(pitch), -math.sin(pitch)])
    right0 = np.array([math.cos(yaw), -math.sin(yaw), 0.0])
    down0 = np.cross(forward, right0)
    right = math.cos(roll) * right0 + math.sin(roll) * down0
    down = -math.sin(roll) * right0 + math.cos(roll) * down0
    return np.stack([right, down, forward])


def angles_from_rotation(rotation: np.ndarray) -> tuple[float, float, float]:
    """(pitch_deg, yaw_deg, roll_deg) of a world -> camera rotation, the inverse of
    :func:`rotation_world_to_camera` (pitch within +-90 degrees)."""
    r = np.asarray(rotation, dtype=np.float64)
    right, forward = r[0], r[2]
    pitch = math.asin(max(-1.0, min(1.0, -forward[2])))
    yaw = math.atan2(forward[0], forward[1])
    right0 = np.array([math.cos(yaw), -math.sin(yaw), 0.0])
    down0 = np.cross(forward, right0)
    roll = math.atan2(float(right @ down0), float(right @ right0))
    return math.degrees(pitch), math.degrees(yaw), math.degrees(roll)


class PinholeIntrinsics(BaseModel):
    """Image size, focal lengths and principal point: what the scenario generator's camera and
    a camera model share."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    image_size: tuple[int, int] = Field(description="image width and height, pixels")
    fx: float = Field(gt=0, description="focal length along image columns, pixels")
    fy: float | None = Field(None, gt=0, description="focal length along image rows, pixels (default fx)")
    cx: float | None = Field(None, description="principal point column, pixels (default (width-1)/2)")
    cy: float | None = Field(None, description="principal point row, pixels (default (height-1)/2)")

    @field_validator("image_size")
    @classmethod
    def _size(cls, v):
        if v[0] < 16 or v[1] < 16:
            raise ValueError("image_size must be at least 16x16 pixels")
        return v

    @property
    def focal(self) -> tuple[float, float]:
        return float(self.fx), float(self.fx if self.fy is None else self.fy)

    @property
    def principal_point(self) -> tuple[float, float]:
        w, h = self.image_size
        return (w - 1) / 2.0 if self.cx is None else float(self.cx), (h - 1) / 2.0 if self.cy is None else float(self.cy)


class CameraModel(PinholeIntrinsics):
    """Intrinsics, distortion and mounting of one camera (see the module docstring)."""

    k1: float = Field(0.0, description="radial distortion k1 (OpenCV model)")
    k2: float = Field(0.0, description="radial distortion k2")
    p1: float = Field(0.0, description="tangential distortion p1")
    p2: float = Field(0.0, description="tangential distortion p2")
    k3: float = Field(0.0, description="radial distortion k3")
    height_m: float = Field(gt=0, description="height of the optical centre above the rail plane, metres")
    pitch_deg: float = Field(0.0, ge=-90, le=90, description="downward tilt of the optical axis, degrees (+ = looking down)")
    roll_deg: float = Field(0.0, ge=-180, le=180, description="rotation about the optical axis, degrees (+ = clockwise as seen from behind)")
    yaw_deg: float = Field(0.0, ge=-180, le=180, description="turn of the optical axis from the track direction, degrees (+ = right)")
    lateral_m: float = Field(0.0, description="offset of the camera from the track centre line, metres (+ = right)")

    # -- intrinsics ------------------------------------------------------------------------

    @property
    def K(self) -> np.ndarray:
        (fx, fy), (cx, cy) = self.focal, self.principal_point
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    @property
    def dist_coeffs(self) -> np.ndarray:
        """OpenCV's distortion vector (k1, k2, p1, p2, k3)."""
        return np.array([getattr(self, k) for k in DISTORTION_KEYS], dtype=np.float64)

    @property
    def distorted(self) -> bool:
        return bool(np.any(self.dist_coeffs != 0.0))

    # -- pose --------------------------------------------------------------------------------

    @property
    def rotation(self) -> np.ndarray:
        """World -> camera rotation (rows: the camera's right, down and forward axes)."""
        return rotation_world_to_camera(self.pitch_deg, self.yaw_deg, self.roll_deg)

    @property
    def position(self) -> np.ndarray:
        return np.array([self.lateral_m, 0.0, self.height_m])

    def plane_homography(self) -> np.ndarray:
        """The track plane (x across, y along, 1) -> ideal (undistorted) image (u, v, 1)."""
        r = self.rotation
        return self.K @ np.column_stack([r[:, 0], r[:, 1], -r @ self.position])

    # -- projection --------------------------------------------------------------------------

    def to_camera(self, points) -> np.ndarray:
        """World points (N, 3) in camera coordinates (N, 3); z is the depth."""
        return (np.asarray(points, dtype=np.float64).reshape(-1, 3) - self.position) @ self.rotation.T

    def project(self, points, *, distort: bool = True) -> np.ndarray:
        """World points (N, 3) -> image points (N, 2), through the lens (``distort``) or ideal;
        NaN for points behind the camera."""
        pc = self.to_camera(points)
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x, y = pc[:, 0] / z, pc[:, 1] / z
        if distort:
            x, y = self._distort(x, y)
        (fx, fy), (cx, cy) = self.focal, self.principal_point
        uv = np.stack([fx * x + cx, fy * y + cy], axis=1)
        uv[~(z > 1e-9)] = np.nan
        return uv

    def _distort(self, x, y):
        k1, k2, p1, p2, k3 = self.dist_coeffs
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        return x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x), y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y

    def undistort(self, uv) -> np.ndarray:
        """Image points (N, 2) as the lens shows them -> where an ideal pinhole camera would show
        them (N, 2). Newton's method on the OpenCV model; NaN where it does not invert."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if not self.distorted:
            return uv.copy()
        (fx, fy), (cx, cy) = self.focal, self.principal_point
        xd, yd = (uv[:, 0] - cx) / fx, (uv[:, 1] - cy) / fy
        k1, k2, p1, p2, k3 = self.dist_coeffs
        x, y = xd.copy(), yd.copy()
        with np.errstate(invalid="ignore", over="ignore"):
            for _ in range(UNDISTORT_STEPS):
                r2 = x * x + y * y
                radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
                d_radial = k1 + r2 * (2 * k2 + 3 * k3 * r2)  # d radial / d r2
                ex = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) - xd
                ey = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y - yd
                # Jacobian of the distorted point by the ideal one
                a = radial + 2 * x * x * d_radial + 2 * p1 * y + 6 * p2 * x
                b = 2 * x * y * d_radial + 2 * p1 * x + 2 * p2 * y
                c = 2 * x * y * d_radial + 2 * p1 * x + 2 * p2 * y
                d = radial + 2 * y * y * d_radial + 6 * p1 * y + 2 * p2 * x
                det = a * d - b * c
                step_x, step_y = (d * ex - b * ey) / det, (a * ey - c * ex) / det
                x, y = x - step_x, y - step_y
                if np.nanmax(np.abs(np.concatenate([step_x, step_y])), initial=0.0) < 1e-15:
                    break
            fx_, fy_ = self._distort(x, y)
            bad = ~(np.hypot(fx_ - xd, fy_ - yd) <= UNDISTORT_TOLERANCE)
        out = np.stack([fx * x + cx, fy * y + cy], axis=1)
        out[bad] = np.nan
        return out

    def horizon_v(self, u) -> np.ndarray:
        """Row of the rail plane's horizon in the ideal image at column(s) u (NaN if vertical)."""
        line = np.linalg.inv(self.plane_homography())[2]
        u = np.asarray(u, dtype=np.float64)
        return np.full(u.shape, np.nan) if line[1] == 0 else -(line[0] * u + line[2]) / line[1]

    def to_dict(self) -> dict:
        """The camera block as written to files: every key, defaults filled in."""
        (fx, fy), (cx, cy) = self.focal, self.principal_point
        out: dict = {"image_size": [int(self.image_size[0]), int(self.image_size[1])], "fx": fx, "fy": fy, "cx": cx, "cy": cy}
        out.update({k: float(getattr(self, k)) for k in (*DISTORTION_KEYS, *MOUNTING_KEYS)})
        return out
