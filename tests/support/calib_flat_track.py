"""An exact pinhole camera over a flat, straight track: the ground truth for calibration tests.

World: x across the track (right positive), y along it (distance), z up; the rails lie in the
plane z = 0 at x = -gauge/2 and +gauge/2. The camera sits at (x0, 0, height) looking along +y,
pitched down by ``pitch_deg``, turned right by ``yaw_deg`` and rolled by ``roll_deg``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fuzzyh_batch.calibration import RailMarks
from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.types import Detections, Rails


@dataclass(frozen=True)
class FlatTrackCamera:
    focal_px: float = 6000.0
    cx: float = 320.0
    cy: float = 240.0
    width: int = 640
    height: int = 480
    camera_height_m: float = 3.0
    pitch_deg: float = 1.146
    yaw_deg: float = 0.0
    roll_deg: float = 0.0
    x0_m: float = 0.0
    gauge_m: float = 1.435

    def rotation(self) -> np.ndarray:
        """World -> camera rotation (camera axes: x right, y down, z forward)."""
        p, y, r = (math.radians(a) for a in (self.pitch_deg, self.yaw_deg, self.roll_deg))
        # Level camera looking along +y: camera x = world x, camera y = -world z, camera z = world y.
        base = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
        yaw = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])  # about world z
        pitch = np.array([[1, 0, 0], [0, math.cos(p), -math.sin(p)], [0, math.sin(p), math.cos(p)]])  # about camera x
        roll = np.array([[math.cos(r), -math.sin(r), 0], [math.sin(r), math.cos(r), 0], [0, 0, 1]])  # about camera z
        return roll @ pitch @ base @ yaw.T

    def camera_points(self, xyz) -> np.ndarray:
        xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
        centre = np.array([self.x0_m, 0.0, self.camera_height_m])
        return (xyz - centre) @ self.rotation().T

    def project(self, xyz) -> np.ndarray:
        c = self.camera_points(xyz)
        return np.stack([self.cx + self.focal_px * c[:, 0] / c[:, 2], self.cy + self.focal_px * c[:, 1] / c[:, 2]], axis=1)

    def ground(self, x, y) -> np.ndarray:
        """Image points of track-plane points (x, y)."""
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        return self.project(np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1))

    def marks(self, distances) -> RailMarks:
        half = self.gauge_m / 2
        items = []
        for d in distances:
            left, right = self.ground([-half, half], [d, d])
            items.append({"distance_m": float(d), "left": tuple(left), "right": tuple(right)})
        return RailMarks(image_size=(self.width, self.height), gauge_m=self.gauge_m, marks=items)

    def vanishing_point(self, direction) -> np.ndarray:
        """Image point where lines of the given world direction meet."""
        c = self.rotation() @ np.asarray(direction, dtype=np.float64)
        return np.array([self.cx + self.focal_px * c[0] / c[2], self.cy + self.focal_px * c[1] / c[2]])

    def horizon_v(self, u) -> np.ndarray:
        """Row of the horizon of the ground plane at column(s) u: the line through the
        vanishing points of two directions in the plane."""
        a, b = self.vanishing_point([0, 1, 0]), self.vanishing_point([1, 1, 0])
        u = np.asarray(u, dtype=np.float64)
        return a[1] + (u - a[0]) * (b[1] - a[1]) / (b[0] - a[0])

    def rails(self, near_m: float = 20.0, far_m: float = 1000.0, samples: int = 300) -> Rails:
        """The rails as this camera sees them from ``near_m`` (or the bottom of the image) to
        ``far_m``: exact (the rails of a straight track are straight lines in the image)."""
        d = np.geomspace(near_m, far_m, samples)
        half = self.gauge_m / 2
        left, right = self.ground(np.full_like(d, -half), d), self.ground(np.full_like(d, half), d)
        inside = (left[:, 1] <= self.height - 1) & (right[:, 1] <= self.height - 1)
        return Rails(left[inside], right[inside], gauge_m=self.gauge_m)

    def person_boxes(self, distances, lateral=0.0, height_m: float = 1.75) -> Detections:
        """Detections of people standing on the track plane at (lateral, distance): the exact
        projected boxes (foot at the bottom centre, width a quarter of the height)."""
        d = np.asarray(distances, dtype=float).reshape(-1)
        x = np.broadcast_to(np.asarray(lateral, dtype=float), d.shape)
        foot = self.ground(x, d)
        head = self.project(np.c_[x, d, np.full(d.shape, height_m)])
        half = 0.125 * (foot[:, 1] - head[:, 1])
        return Detections(np.c_[foot[:, 0] - half, head[:, 1], foot[:, 0] + half, foot[:, 1]], label=["person"] * len(d))


def build_estimator(name: str, **params):
    """An estimator built through the registry from its validated parameters, as a pipeline would."""
    spec = get_registry().get("estimator", name)
    return spec.build(spec.params.model_validate(params))


@dataclass(frozen=True)
class CurvedTrackCamera(FlatTrackCamera):
    """The same camera over a flat track that runs straight to ``curve_start_m``, then turns on
    a circular arc of ``radius_m`` (+ = to the right), like the ``curved`` scenario. Track
    points are (lateral, chainage): the point at arc length ``chainage`` along the centre line,
    moved ``lateral`` to the right of it."""

    focal_px: float = 3535.0
    camera_height_m: float = 3.5
    pitch_deg: float = 2.2
    yaw_deg: float = -1.5  # as the `curved` scenario sees it: the track in view to 600 m
    curve_start_m: float = 100.0
    radius_m: float = 2000.0

    def plan(self, lateral, chainage) -> np.ndarray:
        """(N, 2) ground-plane points (x right, y ahead) of track points."""
        lateral, s = np.broadcast_arrays(np.asarray(lateral, float).ravel(), np.asarray(chainage, float).ravel())
        r = self.radius_m
        heading = np.maximum(s - self.curve_start_m, 0.0) / r
        x = r * (1.0 - np.cos(heading)) + lateral * np.cos(heading)
        y = np.minimum(s, self.curve_start_m) + r * np.sin(heading) - lateral * np.sin(heading)
        return np.stack([x, y], axis=1)

    def ground(self, x, y) -> np.ndarray:
        """Image points of track points (x = lateral, y = chainage)."""
        p = self.plan(x, y)
        return self.project(np.c_[p, np.zeros(len(p))])

    def person_boxes(self, distances, lateral=0.0, height_m: float = 1.75) -> Detections:
        d = np.asarray(distances, dtype=float).reshape(-1)
        x = np.broadcast_to(np.asarray(lateral, dtype=float), d.shape)
        p = self.plan(x, d)
        foot = self.project(np.c_[p, np.zeros(len(d))])
        head = self.project(np.c_[p, np.full(d.shape, height_m)])
        half = 0.125 * (foot[:, 1] - head[:, 1])
        return Detections(np.c_[foot[:, 0] - half, head[:, 1], foot[:, 0] + half, foot[:, 1]], label=["person"] * len(d))
