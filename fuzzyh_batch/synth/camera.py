"""A pinhole camera with radial distortion (OpenCV's k1, k2 model) and a pose in the world.

World (Cartesian) axes: X right across the track at the camera, Y forward along the track's
initial direction, Z up; the origin is on the track centre line at the camera's cross-section,
in the rail plane. Image coordinates are OpenCV's: pixel (column j, row i) has its centre at
(u, v) = (j, i) and covers [j-0.5, j+0.5] x [i-0.5, i+0.5].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# One convention of axes and angles for the generator and the calibration from a camera model.
from fuzzyh_batch.calibration.camera import rotation_world_to_camera  # noqa: F401  (re-exported)


@dataclass(frozen=True)
class Camera:
    fx: float
    fy: float
    cx: float
    cy: float
    k1: float
    k2: float
    position: np.ndarray  # (3,) world
    rotation: np.ndarray  # (3, 3) world -> camera

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist_coeffs(self) -> np.ndarray:
        """OpenCV distortion vector (k1, k2, p1, p2, k3)."""
        return np.array([self.k1, self.k2, 0.0, 0.0, 0.0])

    @property
    def distorted(self) -> bool:
        return self.k1 != 0.0 or self.k2 != 0.0

    def with_rotation(self, rotation: np.ndarray) -> "Camera":
        return Camera(self.fx, self.fy, self.cx, self.cy, self.k1, self.k2, self.position, rotation)

    # -- world -> image -------------------------------------------------------------------

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points, dtype=np.float64) - self.position) @ self.rotation.T

    def project(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) world points -> (N, 2) distorted image points; NaN behind the camera."""
        pc = self.to_camera(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = pc[:, 0] / z
            y = pc[:, 1] / z
        x, y = self.distort(x, y)
        uv = np.stack([self.fx * x + self.cx, self.fy * y + self.cy], axis=1)
        uv[~(z > 1e-9)] = np.nan
        return uv

    def distort(self, x, y):
        if not self.distorted:
            return x, y
        r2 = x * x + y * y
        f = 1.0 + r2 * (self.k1 + self.k2 * r2)
        return x * f, y * f

    # -- image -> world -------------------------------------------------------------------

    def undistort_normalized(self, xd, yd, max_iterations: int = 500, tolerance: float = 1e-14):
        """Distorted normalised coordinates -> ideal ones (fixed-point iteration, as OpenCV).

        Twelve steps reach float64 precision for the mild distortion of long-range lenses;
        strong (wide-angle) distortion converges slower, so from then on the iteration runs
        until no coordinate moves by more than ``tolerance``."""
        if not self.distorted:
            return xd, yd
        x, y = xd, yd
        for step in range(max_iterations):
            r2 = x * x + y * y
            f = 1.0 + r2 * (self.k1 + self.k2 * r2)
            nx, ny = xd / f, yd / f
            if step >= 11 and (step - 11) % 4 == 0:
                moved = max(float(np.max(np.abs(nx - x), initial=0.0)), float(np.max(np.abs(ny - y), initial=0.0)))
                x, y = nx, ny
                if moved <= tolerance:
                    break
            else:
                x, y = nx, ny
        return x, y

    def pixel_rays(self, u, v) -> np.ndarray:
        """World directions (..., 3) of the rays through distorted image points (u, v)."""
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        x, y = self.undistort_normalized((u - self.cx) / self.fx, (v - self.cy) / self.fy)
        cam = np.stack([x, y, np.ones_like(x)], axis=-1)
        return cam @ self.rotation  # (R^T d) for row vectors

    def ideal_rays(self, u, v) -> np.ndarray:
        """World directions of rays through ideal (undistorted) pinhole image points."""
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        cam = np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u)], axis=-1)
        return cam @ self.rotation
