"""`hough`: straight rails from line segments that share a vanishing point.

1. Ridge pixels: the across-rail ridge response (one scale) in noise sigmas, thinned to its
   maxima along each row, above ``threshold_sigma``.
2. Segments: probabilistic Hough transform (OpenCV ``HoughLinesP``).
3. Vanishing point: the intersection of two segments' lines that the most segment length
   passes through (within ``vp_tolerance_px``). Parallel lines of the track bed (both rails,
   sleeper ends) meet there; clutter does not.
4. Rails: the segments through that point, grouped by direction; the pair of directions
   with the most segment length on either side of the track's middle, nearest the image
   centre (or the previous frame's rails), are the rails.
5. Refinement: each rail's ridge is measured on every row along its line, a straight line
   fitted to the hits, and the rail ends where its ridge is lost.
"""

from __future__ import annotations

import cv2
import numpy as np
from pydantic import Field

from fuzzyh_batch.params import InputPath
from fuzzyh_batch.rails.common import RidgeFinderParams, ground_reach, rails_with_extrapolation, sign_options
from fuzzyh_batch.rails.fit import extent_from_bottom, robust_line, trim_sparse_top
from fuzzyh_batch.rails.marks_rails import load_rail_marks
from fuzzyh_batch.rails.model import GroundMap
from fuzzyh_batch.rails.ridge import ALONG_SIGMAS, SCALES, ridge_filter, robust_sigma, search_band, working_image
from fuzzyh_batch.types import Frame, Rails

MAX_SEGMENTS = 80
SCALE = 1  # index into SCALES: rails one to a few pixels wide


class HoughParams(RidgeFinderParams):
    calibration: InputPath | None = Field(
        None,
        description="rail marks file or calibration file: its gauge_m, and its plane for the track beyond the found "
        "rails; optional",
    )
    min_segment_px: int = Field(20, ge=4, description="shortest line segment used, pixels")
    max_segment_gap_px: int = Field(4, ge=0, description="gap along a segment bridged by the Hough transform, pixels")
    vp_tolerance_px: float = Field(
        2.0, gt=0, description="how close a segment's line must pass to the vanishing point to count, pixels"
    )


class HoughFinder:
    def __init__(self, params: HoughParams):
        self.params = params
        marks = load_rail_marks(params.calibration) if params.calibration is not None else None
        self.gauge_m = marks.gauge_m if marks is not None else params.gauge_m
        self._ground = GroundMap.from_marks(marks) if marks is not None else None
        self.previous: Rails | None = None

    def find(self, frame: Frame) -> Rails | None:
        image = working_image(frame)
        best = None
        for sign in sign_options(self.params.polarity):
            got = self._find(image, sign)
            if got is not None and (best is None or got[0] > best[0]):
                best = got
        self.previous = None if best is None else best[1]
        return self.previous

    def _find(self, image: np.ndarray, sign: float) -> tuple[float, Rails] | None:
        p = self.params
        h, w = image.shape
        response = ridge_filter(image, SCALE)
        z = sign * response / robust_sigma(response)
        ridge = (z >= p.threshold_sigma) & (z >= np.roll(z, 1, axis=1)) & (z >= np.roll(z, -1, axis=1))
        # A rail has ballast of about the same brightness on both sides; the edge of the
        # ballast bed or of a person does not.
        smooth = cv2.GaussianBlur(image, (1, 0), sigmaX=0.1, sigmaY=ALONG_SIGMAS[SCALE])
        d = int(np.ceil(2.0 * SCALES[SCALE])) + 1
        left, right = np.roll(smooth, d, axis=1), np.roll(smooth, -d, axis=1)
        depth = sign * (smooth - 0.5 * (left + right))
        ridge &= np.abs(left - right) <= 1.5 * np.maximum(depth, 0.0)
        segs = cv2.HoughLinesP(
            ridge.astype(np.uint8) * 255, 1, np.pi / 360, threshold=p.min_segment_px,
            minLineLength=p.min_segment_px, maxLineGap=p.max_segment_gap_px,
        )
        if segs is None:
            return None
        segs = segs.reshape(-1, 4).astype(np.float64)
        du, dv = segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]
        segs = segs[np.abs(dv) * 2 >= np.abs(du)]  # rails are steeper than 1:2 in this image
        if len(segs) < 2:
            return None
        length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
        order = np.argsort(-length)[:MAX_SEGMENTS]
        segs, length = segs[order], length[order]
        vp = _vanishing_point(segs, length, p.vp_tolerance_px)
        if vp is None:
            return None
        pair = self._rail_pair(segs, length, vp, w, h)
        if pair is None:
            return None
        score, lines = pair
        rails = self._refine(image, vp, lines, sign)
        if rails is None:
            return None
        return score, rails

    def _rail_pair(self, segs, length, vp, w, h):
        """The two directions through the vanishing point (as u on the bottom row) with the
        most segment length, one on each side of the middle of the pair."""
        u_vp, v_vp = vp
        mid_u = 0.5 * (segs[:, 0] + segs[:, 2])
        mid_v = 0.5 * (segs[:, 1] + segs[:, 3])
        below = mid_v > v_vp + 2
        through = _distance_to_point(segs, u_vp, v_vp) <= self.params.vp_tolerance_px
        keep = below & through
        if keep.sum() < 2:
            return None
        bottom = h - 1.0
        # Where each segment's line through the vanishing point meets the bottom row.
        u_bottom = u_vp + (mid_u[keep] - u_vp) * (bottom - v_vp) / (mid_v[keep] - v_vp)
        weight = length[keep]
        bins = np.arange(np.floor(u_bottom.min()) - 4, np.ceil(u_bottom.max()) + 5, 2.0)
        if len(bins) < 2:
            return None
        hist, edges = np.histogram(u_bottom, bins=bins, weights=weight)
        hist = np.convolve(hist, [0.5, 1.0, 0.5], mode="same")
        peaks = [i for i in range(len(hist)) if hist[i] > 0 and hist[i] >= hist[max(i - 1, 0)] and hist[i] >= hist[min(i + 1, len(hist) - 1)]]
        centres = 0.5 * (edges[:-1] + edges[1:])
        best = None
        prev = None
        if self.previous is not None:
            prev = np.array(self.previous.u_at(self.previous.bottom_row), dtype=np.float64).ravel()
        for i in peaks:
            for j in peaks:
                ul, ur = centres[i], centres[j]
                if ur - ul < 12:
                    continue
                mid = 0.5 * (ul + ur)
                score = (hist[i] + hist[j]) * (1.0 - 0.5 * min(abs(mid - w / 2) / (w / 2), 1.0))
                if prev is not None and np.all(np.isfinite(prev)) and abs(ul - prev[0]) < 10 and abs(ur - prev[1]) < 10:
                    score *= 2.0  # the rails of the last frame are the likeliest
                if best is None or score > best[0]:
                    best = (score, (ul, ur))
        if best is None:
            return None
        score, (ul, ur) = best
        # Refine each rail's bottom u with the segments of its peak.
        lines = []
        for u0 in (ul, ur):
            near = np.abs(u_bottom - u0) <= 3.0
            lines.append(float(np.average(u_bottom[near], weights=weight[near])))
        return float(score), lines

    def _refine(self, image, vp, u_bottoms, sign) -> Rails | None:
        p = self.params
        h, w = image.shape
        u_vp, v_vp = vp
        v0 = int(max(np.ceil(v_vp + 1), 0))
        v = np.arange(v0, h, dtype=np.float64)
        if len(v) < p.min_rows:
            return None
        bottom = h - 1.0
        preds = [u_vp + (ub - u_vp) * (v - v_vp) / (bottom - v_vp) for ub in u_bottoms]
        gauge = preds[1] - preds[0]
        rows = gauge >= p.min_gauge_px
        v, gauge, preds = v[rows], gauge[rows], [q[rows] for q in preds]
        if len(v) < p.min_rows:
            return None
        noise: dict[int, float] = {}
        out = []
        for pred in preds:
            hits = search_band(
                image, v, pred, np.clip(0.25 * gauge, 1.0, 3.0), gauge * (p.rail_width_m / self.gauge_m), sign,
                p.threshold_sigma, noise=noise, ground_px=ground_reach(gauge),
            )
            fit = robust_line(v[hits.found], hits.u[hits.found], min_points=p.min_rows // 2)
            if fit is None:
                return None
            a, b = fit
            resid = np.abs(hits.u - (a + b * v))
            found = hits.found & (resid <= 1.5)
            top = trim_sparse_top(found, extent_from_bottom(found, np.maximum(6.0, 1.5 * gauge)))
            hit_rows = np.flatnonzero(found)
            if top >= len(v) or hit_rows.size == 0:
                return None
            bottom_i = int(hit_rows[-1])
            if bottom_i - top + 1 < p.min_rows:
                return None
            out.append((a, b, v[top], v[bottom_i]))
        rows = np.arange(max(out[0][2], out[1][2]), min(out[0][3], out[1][3]) + 1)
        if len(rows) < p.min_rows:
            return None
        ul, ur = (a + b * rows for a, b, _, _ in out)
        return rails_with_extrapolation(rows, ul, ur, p, self.gauge_m, self._ground)


def _distance_to_point(segs: np.ndarray, u: float | np.ndarray, v: float | np.ndarray) -> np.ndarray:
    """Perpendicular distance (px) of point(s) from each segment's infinite line:
    shape (len(segs),) for one point, (points, len(segs)) for arrays."""
    x1, y1, x2, y2 = (segs[:, i] for i in range(4))
    n = np.hypot(x2 - x1, y2 - y1)
    u = np.asarray(u, dtype=np.float64)[..., None]
    v = np.asarray(v, dtype=np.float64)[..., None]
    return np.abs((x2 - x1) * (y1 - v) - (x1 - u) * (y2 - y1)) / n


def _vanishing_point(segs: np.ndarray, length: np.ndarray, tolerance: float) -> tuple[float, float] | None:
    """The pairwise intersection of segment lines supported by the most segment length."""
    x1, y1, x2, y2 = (segs[:, i] for i in range(4))
    # Lines u = a + b v.
    b = (x2 - x1) / (y2 - y1)
    a = x1 - b * y1
    i, j = np.triu_indices(len(segs), k=1)
    db = b[i] - b[j]
    ok = np.abs(db) > 0.02
    i, j, db = i[ok], j[ok], db[ok]
    if i.size == 0:
        return None
    v = (a[j] - a[i]) / db
    u = a[i] + b[i] * v
    # The point must lie above both segments (rails converge going up the image).
    top = np.minimum(np.minimum(y1[i], y2[i]), np.minimum(y1[j], y2[j]))
    ok = v < top - 2
    u, v = u[ok], v[ok]
    if u.size == 0:
        return None
    d = _distance_to_point(segs, u, v)  # (candidates, segments)
    support = ((d <= tolerance) * length[None, :]).sum(axis=1)
    best = int(np.argmax(support))
    # Least-squares point of the supporting lines (more accurate than one intersection).
    sup = d[best] <= tolerance
    return _least_squares_point(segs[sup]) or (float(u[best]), float(v[best]))


def _least_squares_point(segs: np.ndarray) -> tuple[float, float] | None:
    if len(segs) < 2:
        return None
    x1, y1, x2, y2 = (segs[:, i] for i in range(4))
    nx, ny = -(y2 - y1), (x2 - x1)
    n = np.hypot(nx, ny)
    nx, ny = nx / n, ny / n
    A = np.stack([nx, ny], axis=1)
    c = nx * x1 + ny * y1
    sol, *_ = np.linalg.lstsq(A, c, rcond=None)
    if not np.all(np.isfinite(sol)):
        return None
    return float(sol[0]), float(sol[1])
