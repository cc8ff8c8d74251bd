"""Upright people: a flat body silhouette standing on the track surface, facing the camera.

The silhouette lies in the vertical plane through the foot point, square to the camera's line
of sight. In plane coordinates (a across, h up, both as fractions of the body's width W and
height H) it is a union of boxes (legs, hips, torso, arms, shoulders, neck) and a superellipse
(head); it spans exactly a in [-W/2, W/2] and h in [0, H]. Each pixel of a person's patch is
cast as ss*ss sub-pixel rays through the full camera model (distortion included), so far
people keep their sub-pixel size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fuzzyh_batch.synth.camera import Camera
from fuzzyh_batch.synth.track import Track

# (a_min, a_max, h_min, h_max) boxes, mirrored about a = 0 where a_min > 0
_BOXES = (
    (0.03, 0.30, 0.00, 0.48),  # legs
    (0.00, 0.30, 0.44, 0.50),  # hips
    (0.00, 0.36, 0.46, 0.82),  # torso
    (0.38, 0.50, 0.42, 0.80),  # arms
    (0.00, 0.50, 0.76, 0.82),  # shoulders
    (0.00, 0.08, 0.80, 0.88),  # neck
)
_HEAD = (0.0, 0.935, 0.16, 0.065)  # centre a, centre h, semi-axis a, semi-axis h
_HEAD_POWER = 4  # a superellipse: head and hair are flatter on top than an ellipse


def silhouette(a: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Whether normalised plane points (a/W, h/H) are inside the body."""
    aa = np.abs(a)
    qa = np.square((a - _HEAD[0]) / _HEAD[2])
    qh = np.square((h - _HEAD[1]) / _HEAD[3])
    inside = qa * qa + qh * qh <= 1.0  # |.|^4: the superellipse of _HEAD_POWER
    for a0, a1, h0, h1 in _BOXES:
        inside |= (aa >= a0) & (aa <= a1) & (h >= h0) & (h < h1)
    return inside


def outline() -> np.ndarray:
    """Normalised (a, h) points whose projections bound the projected silhouette."""
    pts = []
    for a0, a1, h0, h1 in _BOXES:
        for a in (a0, a1, -a0, -a1):
            pts += [(a, h0), (a, h1)]
    ang = np.linspace(0, 2 * np.pi, 145)
    c, s = np.cos(ang), np.sin(ang)
    e = 2.0 / _HEAD_POWER
    pts += list(zip(_HEAD[0] + _HEAD[2] * np.sign(c) * np.abs(c) ** e, _HEAD[1] + _HEAD[3] * np.sign(s) * np.abs(s) ** e))
    return np.array(pts, dtype=np.float64)


_OUTLINE = outline()


@dataclass(frozen=True)
class PlacedPerson:
    """A person at one instant: foot point in the world and the axes of its plane."""

    foot: np.ndarray  # (3,) world
    normal: np.ndarray  # horizontal, from the camera towards the person
    across: np.ndarray  # horizontal, to the person's left as the camera sees it (image right)
    height_m: float
    width_m: float

    @classmethod
    def facing(cls, foot: np.ndarray, camera_position: np.ndarray, height_m: float, width_m: float) -> "PlacedPerson":
        n = np.array([foot[0] - camera_position[0], foot[1] - camera_position[1], 0.0])
        n /= np.linalg.norm(n)
        across = np.array([n[1], -n[0], 0.0])
        return cls(np.asarray(foot, dtype=np.float64), n, across, float(height_m), float(width_m))

    def world_points(self, normalised: np.ndarray) -> np.ndarray:
        a = normalised[:, 0:1] * self.width_m
        h = normalised[:, 1:2] * self.height_m
        return self.foot + a * self.across + h * np.array([0.0, 0.0, 1.0])

    def image_box(self, camera: Camera) -> tuple[float, float, float, float] | None:
        uv = camera.project(self.world_points(_OUTLINE))
        if not np.isfinite(uv).all():
            return None
        return float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()), float(uv[:, 1].max())

    def coverage(self, camera: Camera, cols: np.ndarray, rows: np.ndarray, ss: int, occluder: Track | None = None) -> np.ndarray:
        """Share of each pixel (rows x cols) covered by the body, from ss*ss rays per pixel.

        The rays form an "n-rooks" pattern: no two share a sub-pixel column or row, so the
        body's many vertical and horizontal edges are resolved to 1/ss^2 of a pixel, not 1/ss.
        With an ``occluder``, rays that meet the track surface before the body do not count
        (a person behind a crest)."""
        # ideal normalised coordinates at the pixel corners (exact undistortion), bilinear in
        # between: over one pixel the undistortion is affine far below 1e-6 px
        cu = np.append(cols - 0.5, cols[-1] + 0.5)
        cv = np.append(rows - 0.5, rows[-1] + 0.5)
        uu, vv = np.meshgrid(cu, cv)
        x, y = camera.undistort_normalized((uu - camera.cx) / camera.fx, (vv - camera.cy) / camera.fy)
        fx, fy = rook_pattern(ss)
        x = _bilinear(x, fx, fy)
        y = _bilinear(y, fx, fy)
        # ray d = R^T (x, y, 1); every quantity below is a linear form in (x, y, 1)
        rel = self.foot - camera.position
        n = camera.rotation @ self.normal
        e = camera.rotation @ self.across
        z = camera.rotation[:, 2]
        t = (rel @ self.normal) / (n[0] * x + n[1] * y + n[2])
        a = (t * (e[0] * x + e[1] * y + e[2]) - rel @ self.across) / self.width_m
        h = (t * (z[0] * x + z[1] * y + z[2]) - rel[2]) / self.height_m
        inside = silhouette(a, h) & (t > 0)
        if occluder is not None and inside.any():
            d = np.stack([x, y, np.ones_like(x)], axis=-1) @ camera.rotation
            t_ground, _, _ = occluder.intersect(camera.position, d)
            inside &= ~(t_ground < t * (1.0 - 1e-9))
        return inside.mean(axis=-1)

    def visible_from(self, camera: Camera, occluder: Track, samples: int = 257) -> float:
        """Lowest height (metres) of the body's centre line that the camera sees over the
        surface in front of it: 0 when the feet are in view, ``height_m`` or more when all is
        hidden."""
        h = np.linspace(0.0, self.height_m, samples)
        points = self.foot + h[:, None] * np.array([0.0, 0.0, 1.0])
        d = points - camera.position
        t_ground, _, _ = occluder.intersect(camera.position, d)
        seen = ~(t_ground < 1.0 - 1e-9)
        return float(h[np.argmax(seen)]) if seen.any() else float("inf")


def rook_pattern(ss: int) -> tuple[np.ndarray, np.ndarray]:
    """ss*ss sub-pixel sample positions in [0, 1)^2, one per sub-column and sub-row, spread
    over the pixel like a rotated grid."""
    n = ss * ss
    i, j = np.divmod(np.arange(n), ss)
    return (i * ss + j + 0.5) / n, (j * ss + i + 0.5) / n


def _bilinear(corners: np.ndarray, fx: np.ndarray, fy: np.ndarray) -> np.ndarray:
    """Values at fractions (fx, fy) of each cell of a corner grid: (R, C, len(fx))."""
    c00, c01 = corners[:-1, :-1, None], corners[:-1, 1:, None]
    c10, c11 = corners[1:, :-1, None], corners[1:, 1:, None]
    top = c00 + (c01 - c00) * fx
    bottom = c10 + (c11 - c10) * fx
    return top + (bottom - top) * fy


def supersampling(height_px: float) -> int:
    """Rays per pixel side (ss*ss rays a pixel): more for small people, whose edges carry most
    of their size."""
    if height_px < 12:
        return 8
    if height_px < 24:
        return 6
    if height_px < 80:
        return 4
    return 3
