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
    across: np.ndarray  # horizontal, square to normal, towards the right of the image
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
        """Share of each pixel (rows x cols) covered by the body, from ss*ss rays per pixel
        (see :func:`coverages`)."""
        return coverages(camera, [(self, cols, rows)], ss, occluder)[0]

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


def coverages(camera: Camera, jobs, ss: int, occluder: Track | None = None) -> list[np.ndarray]:
    """For each job (placed person, cols, rows): the share of each pixel (rows x cols) covered
    by the body, from ss*ss rays per pixel, all jobs in one batch of array work.

    The rays form an "n-rooks" pattern: no two share a sub-pixel column or row, so the body's
    many vertical and horizontal edges are resolved to 1/ss^2 of a pixel, not 1/ss. With an
    ``occluder``, rays that meet the track surface before the body do not count (a person
    behind a crest)."""
    # ideal normalised coordinates at the pixel corners (exact undistortion), bilinear in
    # between: over one pixel the undistortion is affine far below 1e-6 px
    grids = []
    for _, cols, rows in jobs:
        cu = np.append(cols - 0.5, cols[-1] + 0.5)
        cv = np.append(rows - 0.5, rows[-1] + 0.5)
        grids.append(np.meshgrid(cu, cv))
    sizes = [uu.size for uu, _ in grids]
    xs, ys = camera.undistort_normalized(
        np.concatenate([((uu - camera.cx) / camera.fx).ravel() for uu, _ in grids]),
        np.concatenate([((vv - camera.cy) / camera.fy).ravel() for _, vv in grids]),
    )
    fx, fy = rook_pattern(ss)
    x = _bilinear_cells(xs, sizes, grids, fx, fy)
    y = _bilinear_cells(ys, sizes, grids, fx, fy)
    # ray d = R^T (x, y, 1); every quantity below is a linear form in (x, y, 1), with each
    # job's constants repeated over its pixels
    pixels = [(len(rows), len(cols)) for _, cols, rows in jobs]
    counts = [r * c for r, c in pixels]

    def per_pixel(values):  # (pixels, 1) for scalars, (pixels, 3) for vectors
        out = np.repeat(np.asarray(values, dtype=np.float64), counts, axis=0)
        return out[:, None] if out.ndim == 1 else out

    rel = [p.foot - camera.position for p, _, _ in jobs]
    n = per_pixel([camera.rotation @ p.normal for p, _, _ in jobs])
    e = per_pixel([camera.rotation @ p.across for p, _, _ in jobs])
    rel_n = per_pixel([r @ p.normal for r, (p, _, _) in zip(rel, jobs)])
    rel_e = per_pixel([r @ p.across for r, (p, _, _) in zip(rel, jobs)])
    rel_z = per_pixel([r[2] for r in rel])
    width = per_pixel([p.width_m for p, _, _ in jobs])
    height = per_pixel([p.height_m for p, _, _ in jobs])
    z = camera.rotation[:, 2]
    t = rel_n / (n[:, 0:1] * x + n[:, 1:2] * y + n[:, 2:3])
    a = (t * (e[:, 0:1] * x + e[:, 1:2] * y + e[:, 2:3]) - rel_e) / width
    h = (t * (z[0] * x + z[1] * y + z[2]) - rel_z) / height
    inside = silhouette(a, h) & (t > 0)
    if occluder is not None and inside.any():
        d = np.stack([x, y, np.ones_like(x)], axis=-1) @ camera.rotation
        t_ground, _, _ = occluder.intersect(camera.position, d)
        inside &= ~(t_ground < t * (1.0 - 1e-9))
    share = inside.mean(axis=-1)
    out, start = [], 0
    for (r, c), k in zip(pixels, counts):
        out.append(share[start : start + k].reshape(r, c))
        start += k
    return out


def _bilinear_cells(values: np.ndarray, sizes, grids, fx: np.ndarray, fy: np.ndarray) -> np.ndarray:
    """Values at fractions (fx, fy) of every cell of each job's corner grid, the grids given
    flattened one after the other: (total cells, len(fx))."""
    parts = {"c00": [], "c01": [], "c10": [], "c11": []}
    start = 0
    for size, (uu, _) in zip(sizes, grids):
        g = values[start : start + size].reshape(uu.shape)
        start += size
        parts["c00"].append(g[:-1, :-1].ravel())
        parts["c01"].append(g[:-1, 1:].ravel())
        parts["c10"].append(g[1:, :-1].ravel())
        parts["c11"].append(g[1:, 1:].ravel())
    c00, c01, c10, c11 = (np.concatenate(parts[k])[:, None] for k in ("c00", "c01", "c10", "c11"))
    top = c00 + (c01 - c00) * fx
    bottom = c10 + (c11 - c10) * fx
    return top + (bottom - top) * fy


def rook_pattern(ss: int) -> tuple[np.ndarray, np.ndarray]:
    """ss*ss sub-pixel sample positions in [0, 1)^2, one per sub-column and sub-row, spread
    over the pixel like a rotated grid."""
    n = ss * ss
    i, j = np.divmod(np.arange(n), ss)
    return (i * ss + j + 0.5) / n, (j * ss + i + 0.5) / n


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
