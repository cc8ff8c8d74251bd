"""Seeds for region growing: the two rails as short lines in a strip at the bottom of the frame
(or higher up, where a camera beside the track sees one rail leave the image sideways).

Near the camera the rails are the widest and strongest ridges of the track bed. In the
bottom strip every candidate line (u at the bottom row, slope du/dv) is scored by the mean
ridge response along it (a small Hough transform over the strip, vectorised per slope);
pairs of peaks that converge upwards, as the two rails of a track do, are the seeds.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from fuzzyh_batch.rails.ridge import SCALES, robust_sigma, ridge_filter

MAX_SLOPE = 2.5  # |du/dv| of a rail near the bottom of the frame


@dataclass(slots=True, frozen=True)
class SeedPair:
    sign: float
    v_ref: float  # the row the u values refer to (the bottom row)
    left_u: float
    left_slope: float
    right_u: float
    right_slope: float
    score: float


def strip_response(strip: np.ndarray, sign: float) -> np.ndarray:
    """Ridge response of the strip in noise sigmas, best over the scales that suit rails
    near the camera; zero where the ground is not alike on both sides (the edge of the
    ballast bed is a step, not a rail)."""
    best = None
    for s in range(1, len(SCALES)):
        r = ridge_filter(strip, s, along=False)
        r = sign * r / robust_sigma(r)
        r[~ballast_on_both_sides(strip, s, sign)] = 0.0
        best = r if best is None else np.maximum(best, r)
    return best


def ballast_on_both_sides(patch: np.ndarray, scale: int, sign: float) -> np.ndarray:
    """Per pixel: the two sides, 2 scales + 1 px away across (axis 1), differ by at most
    1.5 times the ridge's depth (the test the band search applies to its hits)."""
    d = int(np.ceil(2.0 * SCALES[scale])) + 1
    left, right = np.roll(patch, d, axis=1), np.roll(patch, -d, axis=1)
    depth = np.maximum(sign * (patch - 0.5 * (left + right)), 0.0)
    return np.abs(left - right) <= 1.5 * depth


def line_scores(response: np.ndarray, v_rows: np.ndarray, v_ref: float, slopes: np.ndarray) -> np.ndarray:
    """Mean response along the line u = u0 + m (v - v_ref) for every slope m and every
    integer u0: shape (len(slopes), width)."""
    h, w = response.shape
    u0 = np.arange(w)
    dv = v_rows - v_ref
    out = np.empty((len(slopes), w), dtype=np.float32)
    rows = np.arange(h)[:, None]
    for i, m in enumerate(slopes):
        idx = u0[None, :] + np.rint(m * dv)[:, None].astype(np.int64)
        inside = (idx >= 0) & (idx < w)
        vals = np.where(inside, response[rows, np.clip(idx, 0, w - 1)], 0.0)
        out[i] = vals.sum(axis=0) / np.maximum(inside.sum(axis=0), 1)
    return out


def find_seed_pairs(
    image: np.ndarray, signs: tuple[float, ...], strip_rows: int, max_pairs: int = 3, bottom: int | None = None
) -> list[SeedPair]:
    """The best rail pairs in a strip of a float32 image, best first: the strip of
    ``strip_rows`` rows ending above row ``bottom`` (default: the bottom of the image)."""
    h, w = image.shape
    bottom = h if bottom is None else bottom
    strip_rows = min(strip_rows, bottom)
    strip = image[bottom - strip_rows : bottom]
    v_rows_all = np.arange(bottom - strip_rows, bottom, dtype=np.float64)
    step = 2
    v_rows = v_rows_all[::step]
    v_ref = float(bottom - 1)
    slopes = np.arange(-MAX_SLOPE, MAX_SLOPE + 1e-9, 2.0 / strip_rows)
    pairs: list[SeedPair] = []
    for sign in signs:
        resp = strip_response(strip, sign)[::step]
        resp = cv2.GaussianBlur(resp, (5, 1), 1.0)  # tolerate the slope grid's +-1 px
        scores = line_scores(resp, v_rows, v_ref, slopes)
        # Score in units of its own spread over all lines: comparable between polarities.
        z = (scores - np.median(scores)) / robust_sigma(scores)
        peaks = _peaks(z, count=12, min_z=4.0)
        pairs += _pairs(peaks, slopes, z, sign, v_ref, h, w, strip_rows)
    pairs.sort(key=lambda p: -p.score)
    return pairs[:max_pairs]


def _peaks(z: np.ndarray, count: int, min_z: float) -> list[tuple[int, int]]:
    dil = cv2.dilate(z, np.ones((5, 9), np.uint8))
    cand = np.argwhere((z >= dil) & (z >= min_z))
    if len(cand) == 0:
        return []
    order = np.argsort(-z[cand[:, 0], cand[:, 1]])[:count]
    return [tuple(c) for c in cand[order]]


def _pairs(peaks, slopes, z, sign, v_ref, h, w, strip_rows) -> list[SeedPair]:
    out = []
    for i in range(len(peaks)):
        for j in range(len(peaks)):
            (mi, ui), (mj, uj) = peaks[i], peaks[j]
            if uj - ui < 8:  # i is left, j is right, at least a few pixels apart
                continue
            sl, sr = slopes[mi], slopes[mj]
            if sr - sl <= 0.02:  # the rails must converge going up the image
                continue
            v_vp = v_ref - (uj - ui) / (sr - sl)
            if not (-2.0 * h <= v_vp <= v_ref - strip_rows - 4):
                continue
            u_vp = ui + sl * (v_vp - v_ref)
            mid = 0.5 * (ui + uj)
            # Prefer the track the camera looks along: centred, vanishing inside the image.
            centrality = 1.0 - 0.5 * min(abs(mid - w / 2) / (w / 2), 1.0)
            vp_inside = 1.0 if -0.25 * w <= u_vp <= 1.25 * w else 0.7
            score = float(z[mi, ui] + z[mj, uj]) * centrality * vp_inside
            out.append(SeedPair(sign, v_ref, float(ui), float(sl), float(uj), float(sr), score))
    return out
