"""Plane homographies between the track plane and the image, and the checks that keep them sane.

World points are (x, y) on the track plane: x across the track, y = distance along it. A
homography ``H`` maps homogeneous world (x, y, 1) to image (u, v, 1) up to scale.

Two ways to fit one:

* ``ends``: the four points at the two ends of a range (left and right rail at each end),
  solved exactly, as the FuzzyH paper does. The direct linear transform (DLT) on four points in
  general position has a one-dimensional null space, so the solution is exact.
* ``lstsq``: every mark inside the range, least squares, with OpenCV's ``findHomography``
  (method 0: normalised DLT, then Levenberg-Marquardt on the reprojection error in the image).
  Minimising the error where the noise is (the clicked or detected image points) averages it
  best; minimising it in metres instead lets the far marks, where a tenth of a pixel is metres,
  pull the fit (measured: twice the RMS distance error on noisy marks).
"""

from __future__ import annotations

import itertools

import cv2
import numpy as np

from fuzzyh_batch.errors import CalibrationError

# A point closer than this to the line through two others counts as collinear (pixels; rail
# points cannot be placed better than a hundredth of a pixel anyway).
COLLINEAR_TOLERANCE_PX = 1e-2
# Condition number above which a fitted matrix is treated as singular.
MAX_CONDITION = 1e12


def normalise_h33(h: np.ndarray) -> np.ndarray:
    """Scale a 3x3 matrix so its [2, 2] entry is 1; where that entry is (numerically) zero,
    scale it to unit Frobenius norm instead, keeping the sign of its largest entry positive."""
    h = np.asarray(h, dtype=np.float64)
    norm = np.linalg.norm(h)
    if norm == 0 or not np.isfinite(norm):
        raise CalibrationError("singular homography (all zero or not finite)")
    if abs(h[2, 2]) > 1e-9 * norm:
        return h / h[2, 2]
    big = h.flat[np.argmax(np.abs(h))]
    return h / (norm * np.sign(big))


def _dlt(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Homography src -> dst by the normalised DLT (Hartley): exact for four points."""

    def similarity(p):
        centre = p.mean(axis=0)
        spread = np.sqrt(((p - centre) ** 2).sum(axis=1)).mean()
        s = np.sqrt(2.0) / spread if spread > 0 else 1.0
        return np.array([[s, 0, -s * centre[0]], [0, s, -s * centre[1]], [0, 0, 1.0]])

    t_src, t_dst = similarity(src), similarity(dst)
    ps = np.c_[src, np.ones(len(src))] @ t_src.T
    pd = np.c_[dst, np.ones(len(dst))] @ t_dst.T
    rows = []
    for (x, y, _), (u, v, _) in zip(ps, pd):
        rows.append([-x, -y, -1, 0, 0, 0, u * x, u * y, u])
        rows.append([0, 0, 0, -x, -y, -1, v * x, v * y, v])
    a = np.asarray(rows)
    _, s, vt = np.linalg.svd(a)
    # A null space of more than one dimension means the points do not fix a homography.
    if len(s) >= 8 and s[7] <= 1e-10 * s[0]:
        raise CalibrationError("the points do not determine a homography (collinear or repeated points)")
    hn = vt[-1].reshape(3, 3)
    return np.linalg.inv(t_dst) @ hn @ t_src


def check_not_collinear(points: np.ndarray, labels: list[str]) -> None:
    """Raise if any three of the given image points lie on one line (or two coincide)."""
    for i, j in itertools.combinations(range(len(points)), 2):
        if np.linalg.norm(points[i] - points[j]) < COLLINEAR_TOLERANCE_PX:
            raise CalibrationError(f"duplicate points: {labels[i]} and {labels[j]} are the same image point")
    for i, j, k in itertools.combinations(range(len(points)), 3):
        a, b, c = points[i], points[j], points[k]
        # Height of the triangle over its longest side: how far off the line the odd one is.
        base = max(np.linalg.norm(b - a), np.linalg.norm(c - a), np.linalg.norm(c - b))
        cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        if abs(cross) / base < COLLINEAR_TOLERANCE_PX:
            raise CalibrationError(f"collinear points: {labels[i]}, {labels[j]} and {labels[k]} lie on one line")


def fit_exact(world: np.ndarray, image: np.ndarray, labels: list[str]) -> np.ndarray:
    """World -> image homography through exactly four point pairs (h33 = 1)."""
    world = np.asarray(world, dtype=np.float64).reshape(4, 2)
    image = np.asarray(image, dtype=np.float64).reshape(4, 2)
    check_not_collinear(image, labels)
    return _finish(_dlt(world, image))


def fit_least_squares(world: np.ndarray, image: np.ndarray) -> np.ndarray:
    """World -> image homography fitted to four or more point pairs, minimising the
    reprojection error in the image (h33 = 1)."""
    world = np.asarray(world, dtype=np.float64).reshape(-1, 2)
    image = np.asarray(image, dtype=np.float64).reshape(-1, 2)
    centred = image - image.mean(axis=0)
    if np.linalg.svd(centred, compute_uv=False)[-1] < COLLINEAR_TOLERANCE_PX:
        raise CalibrationError("collinear points: every image point lies on one line")
    _dlt(world, image)  # raises on other degenerate point sets
    h, _ = cv2.findHomography(world, image, 0)
    if h is None:
        raise CalibrationError("least-squares fit failed: the points do not determine a homography")
    return _finish(h)


def _invert(h: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(h)) or np.linalg.cond(h) > MAX_CONDITION:
        raise CalibrationError("singular homography: the matrix cannot be inverted")
    return np.linalg.inv(h)


def _finish(h: np.ndarray) -> np.ndarray:
    h = normalise_h33(h)
    if np.linalg.cond(h) > MAX_CONDITION:
        raise CalibrationError("singular homography: the matrix cannot be inverted")
    return h


def inverse(h: np.ndarray) -> np.ndarray:
    """The image -> track plane matrix, normalised so its [2, 2] entry is 1 where possible."""
    return normalise_h33(_invert(np.asarray(h, dtype=np.float64)))


def apply(h: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Homogeneous (N, 3) result of ``h @ (x, y, 1)`` for (N, 2) points."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return points @ h[:, :2].T + h[:, 2]
