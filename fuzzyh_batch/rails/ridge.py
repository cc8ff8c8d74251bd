"""Ridge search along a predicted rail: the measuring step every rail finder shares.

A rail in a thermal frame is a thin line a few counts brighter or darker than the ballast
(warmer or colder, shown on a white-hot or black-hot palette). Across the rail, the image
profile is a ridge; its centre is where the second derivative across it is most negative
(bright rail) or most positive (dark rail).

Rather than filtering the whole frame, the image is resampled into a *straightened band*
around the predicted rail: row i of the band holds the pixels u_pred(v_i) + k - b, k = 0..2b.
Smoothing the band along its rows' direction is then smoothing along the rail itself (curved
or not), and the ridge filter runs on a few thousand pixels instead of the whole frame.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from fuzzyh_batch.rails.fit import count_true, gradient, median
from fuzzyh_batch.types import Frame

# Scales (Gaussian sigma, pixels) of the across-rail second-derivative filter. Each row uses
# the one nearest to the rail's expected width there: sub-pixel far away, several px near.
SCALES = np.array([0.8, 1.3, 2.1, 3.4], dtype=np.float64)
# Smoothing along the rail (rows) for each scale: thin far rails are faint and nearly
# straight in the band, so they are averaged over more rows.
ALONG_SIGMAS = np.array([2.5, 2.0, 1.5, 1.5], dtype=np.float64)
MAD_TO_SIGMA = 1.4826
_SCALE_EDGES = np.sqrt(SCALES[:-1] * SCALES[1:])  # nearest scale in log terms
_LEVEL = 100  # noise-dict key offset: noise of the smoothed band itself, per scale
_UNSMOOTHED = 10  # noise-dict key offset: the same without smoothing along the rail


def working_image(frame_or_image) -> np.ndarray:
    """The frame as a float32 grey image. 16-bit counts stay counts: every threshold is in
    units of the measured noise, so no scaling to 8 bits (and no loss of precision) is needed."""
    image = frame_or_image.image if isinstance(frame_or_image, Frame) else np.asarray(frame_or_image)
    if image.ndim == 3:
        if image.shape[2] == 1:
            image = image[:, :, 0]
        else:
            image = image[:, :, :3]
            if image.dtype not in (np.uint8, np.uint16, np.float32):
                image = image.astype(np.float32)
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return np.ascontiguousarray(image, dtype=np.float32)


def scale_index(rail_width_px: np.ndarray) -> np.ndarray:
    """Index into SCALES for rails of the given width (px): sigma ~ width / 2, at least the
    smallest scale (thin rails are blurred by the optics anyway)."""
    return _SCALE_EDGES.searchsorted(np.asarray(rail_width_px, dtype=np.float64) * 0.5)


def _kernels(sigma: float) -> np.ndarray:
    r = int(np.ceil(3.5 * sigma))
    x = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma) ** 2)
    g /= g.sum()
    # Scale-normalised negative second derivative: a bright ridge gives a positive peak.
    d2 = -(x**2 / sigma**4 - 1.0 / sigma**2) * g * sigma**2
    d2 -= d2.mean()  # zero DC: flat ground gives exactly zero
    return d2.astype(np.float32)


_D2 = [_kernels(s) for s in SCALES]
_ALONG = [cv2.getGaussianKernel(int(2 * np.ceil(3 * s) + 1), s).astype(np.float32) for s in ALONG_SIGMAS]
_NONE = np.ones((1, 1), np.float32)
_D2_REACH = int(np.ceil(3.5 * SCALES[-1]))  # half the widest second-derivative kernel
_SIDE_PX = (np.ceil(2.0 * SCALES).astype(np.int64) + 1).tolist()  # where _rail_like looks beside a pixel, per scale


def ridge_filter(patch: np.ndarray, scale: int, along: bool = True) -> np.ndarray:
    """Across-rail ridge response of a (straightened) patch at SCALES[scale]: smoothing along
    axis 0 (unless ``along`` is False), negative second derivative along axis 1 (positive on
    bright ridges)."""
    ky = _ALONG[scale] if along else _NONE
    return cv2.sepFilter2D(patch, cv2.CV_32F, _D2[scale], ky, borderType=cv2.BORDER_REFLECT)


def robust_sigma(values: np.ndarray, max_samples: int = 1500) -> float:
    """Noise level of a response: median absolute deviation, as a Gaussian sigma (on an
    evenly spread subsample of at most ``max_samples`` values: it is a noise level, not a
    statistic that needs every pixel)."""
    values = values.ravel()
    if values.size > max_samples:
        values = values[:: values.size // max_samples + 1]
    med = median(values)
    s = float(median(np.abs(values - med))) * MAD_TO_SIGMA
    return s if s > 1e-9 else 1e-9


@dataclass(slots=True)
class RidgeHits:
    """What a band search found on each searched row: ``u`` sub-pixel rail centre (NaN where
    nothing), ``strength`` the ridge response in noise sigmas, ``found`` a usable hit,
    ``measured`` whether the row was searched at all (None: every row was)."""

    v: np.ndarray
    u: np.ndarray
    strength: np.ndarray
    found: np.ndarray
    measured: np.ndarray | None = None

    def measured_rows(self) -> np.ndarray:
        return np.ones(len(self.v), dtype=bool) if self.measured is None else self.measured


def sample_band(
    image: np.ndarray, v: np.ndarray, u_pred: np.ndarray, half: int, slope: np.ndarray, stretch: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The straightened band: (len(v), 2*half+1) bilinear samples on the normal of the
    predicted curve through (u_pred(v), v) (``slope`` = du/dv), one pixel apart, offsets
    -half..half; and a mask of the samples inside the image. A normal offset k is a
    horizontal offset k * sqrt(1 + slope^2) (``stretch``, computed when None): the rows'
    direction matters on curves."""
    if stretch is None:
        stretch = np.sqrt(1.0 + slope * slope)
    nu, nv = 1.0 / stretch, -slope / stretch
    offsets = _offsets(half)[0]
    # u_pred + offset * nu, as float32 maps (products and sums in place: the same numbers).
    map_x = np.multiply.outer(nu, offsets)
    map_x += u_pred[:, None]
    map_x = map_x.astype(np.float32)
    map_y = np.multiply.outer(nv, offsets)
    map_y += v[:, None]
    map_y = map_y.astype(np.float32)
    band = cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    h, w = image.shape[:2]
    inside = (map_x >= 0) & (map_x <= w - 1) & (map_y >= 0) & (map_y <= h - 1)
    return band, inside


def search_band(
    image: np.ndarray,
    v: np.ndarray,
    u_pred: np.ndarray,
    search_px: np.ndarray,
    rail_width_px: np.ndarray,
    sign: float,
    threshold: float,
    half: int | None = None,
    noise: dict[int, float] | None = None,
    ground_px: np.ndarray | None = None,
    along: bool = True,
    slope: np.ndarray | None = None,
) -> RidgeHits:
    """Find the rail's ridge on consecutive rows ``v`` within ``search_px`` (horizontally)
    of ``u_pred``; ``rail_width_px`` is the rail's horizontal width.

    ``sign`` +1 looks for bright rails, -1 for dark ones. A hit must be a local maximum of the
    response, inside the search window, at least ``threshold`` noise sigmas strong.
    Fully vectorised: one remap, one small filter per scale, masked argmax per row.
    ``noise`` (scale index -> response sigma) is measured on this band where missing and
    filled in, so that a caller can reuse it for the other searches of a frame.
    ``ground_px`` (per row, default the whole band) is how far either side of the predicted
    rail the ground level is taken from: far away the band is wider than the ballast bed,
    and the terrain beside the bed is not the rail's ground.
    ``along=False`` measures every row on its own (no smoothing along the rail): less
    sensitive, but nothing from the rows around (the end of a rail, a person just beyond it)
    reaches a row. ``slope`` (du/dv per row) is the predicted curve's, from ``u_pred``
    when None; given, ``v`` need not be one run of rows (with ``along=False``, several
    rails' rows searched at once).
    """
    band = Band(v, u_pred, search_px, rail_width_px, ground_px, slope)
    return search_bands(image, [band], sign, threshold, half, noise, along)[0]


@dataclass(slots=True)
class Band:
    """One rail's rows to search: the per-row arguments of :func:`search_band`."""

    v: np.ndarray
    u_pred: np.ndarray
    search_px: np.ndarray
    rail_width_px: np.ndarray
    ground_px: np.ndarray | None = None
    slope: np.ndarray | None = None


@dataclass(slots=True)
class _Prepared:
    """A band's rows on the rail's normal: slope, stretch, search reach, scale."""

    v: np.ndarray
    u_pred: np.ndarray
    slope: np.ndarray
    stretch: np.ndarray
    search: np.ndarray
    search_max: int
    half: int
    scales: np.ndarray
    ground_px: np.ndarray | None


def _prepare(b: Band, half: int | None) -> _Prepared:
    v = np.asarray(b.v, dtype=np.float64)
    u_pred = np.asarray(b.u_pred, dtype=np.float64)
    n = len(v)
    slope = b.slope
    if slope is None:
        slope = gradient(u_pred, v) if n > 1 else np.zeros(n)
    stretch = np.sqrt(1.0 + slope * slope)
    # Search and widths across the rail (on its normal), from horizontal ones.
    search = np.rint(np.asarray(b.search_px, dtype=np.float64) / stretch)
    np.maximum(search, 1, out=search)
    search = search.astype(np.int64)
    search_max = int(np.maximum.reduce(search, axis=None))  # search.max(), without its wrapper
    if half is None:
        half = search_max + _D2_REACH + 1
    np.minimum(search, half - 1, out=search)
    scales = scale_index(np.asarray(b.rail_width_px, dtype=np.float64) / stretch)
    ground = None if b.ground_px is None else np.asarray(b.ground_px, dtype=np.float64) / stretch
    return _Prepared(v, u_pred, slope, stretch, search, search_max, half, scales, ground)


def search_bands(
    image: np.ndarray,
    bands: list[Band],
    sign: float,
    threshold: float,
    half: int | None = None,
    noise: dict[int, float] | None = None,
    along: bool = True,
) -> list[RidgeHits]:
    """:func:`search_band` on each of several rails' rows (``bands``, in order): the same
    hits, the same noise levels measured (in the same order), fewer calls. Bands as wide as
    each other are sampled and searched as one, each filtered along the rail on its own rows
    only (a frame searches both rails in one go, where the cost of a search is mostly the
    number of calls rather than of pixels)."""
    noise = {} if noise is None else noise
    prepared = [_prepare(b, half) for b in bands]
    out: list[RidgeHits] = []
    i = 0
    while i < len(prepared):
        j = i + 1
        while (
            j < len(prepared)
            and prepared[j].half == prepared[i].half
            and (prepared[j].ground_px is None) == (prepared[i].ground_px is None)
        ):
            j += 1
        out += _search_prepared(image, prepared[i:j], sign, threshold, noise, along)
        i = j
    return out


def _search_prepared(
    image: np.ndarray, parts: list[_Prepared], sign: float, threshold: float, noise: dict[int, float], along: bool
) -> list[RidgeHits]:
    """The search of bands of one width, as one band (see search_bands)."""
    if len(parts) == 1:
        p = parts[0]
        v, u_pred, slope, stretch, search, ground_px = p.v, p.u_pred, p.slope, p.stretch, p.search, p.ground_px
    else:
        cat = np.concatenate
        v, u_pred, slope = cat([p.v for p in parts]), cat([p.u_pred for p in parts]), cat([p.slope for p in parts])
        stretch, search = cat([p.stretch for p in parts]), cat([p.search for p in parts])
        ground_px = None if parts[0].ground_px is None else cat([p.ground_px for p in parts])
    half = parts[0].half
    n = len(v)
    width = 2 * half + 1
    band, inside = sample_band(image, v, u_pred, half, slope, stretch)  # the stretch _prepare computed
    response = np.empty_like(band)
    smooth = np.empty_like(band)
    # The smoothed band on either side of each pixel, 2 scales + 1 px away (for _rail_like).
    left_of, right_of = np.empty_like(band), np.empty_like(band)
    level_noise = np.empty(n)
    start = 0
    for p in parts:
        stop = start + len(p.v)
        for s, rows in _scale_blocks(p.scales, start):
            # Filter only the rows of this scale (one block: the rail widens down the image),
            # with the along-rail kernel's reach of context, from this band's rows only.
            reach = len(_ALONG[s]) // 2 if along else 0
            first, last = (rows.start, rows.stop - 1) if isinstance(rows, slice) else (rows[0], rows[-1])
            lo, hi = max(first - reach, start), min(last + reach + 1, stop)
            block = band[lo:hi]
            r = ridge_filter(block, s, along)
            # Noise of this scale, measured on the band away from the rail (a wide near rail's
            # response fills much of the band): thresholds hold for any bit depth and gain.
            sm = cv2.sepFilter2D(block, cv2.CV_32F, _NONE, _ALONG[s], borderType=cv2.BORDER_REFLECT) if along else block
            key = s if along else _UNSMOOTHED + s
            if key not in noise:
                outer = np.abs(np.arange(width) - half) > p.search_max + int(np.ceil(2.0 * SCALES[s]))
                if count_true(outer) * len(r) < 60:
                    outer[:] = True
                noise[key] = robust_sigma(r[:, outer])
                # ... and of the smoothed image itself (from neighbouring pixels' differences).
                noise[_LEVEL + key] = robust_sigma(np.diff(sm[:, outer], axis=1)) / np.sqrt(2.0)
            own = slice(rows.start - lo, rows.stop - lo) if isinstance(rows, slice) else rows - lo
            # sign * r / noise, one pass fewer (sign is +-1: the same numbers).
            response[rows] = r[own] / (sign * noise[key])
            sm = sm[own]
            smooth[rows] = sm
            level_noise[rows] = noise[_LEVEL + key]
            left_cols, right_cols = _side_columns(width, min(_SIDE_PX[s], width - 1))
            left_of[rows] = sm.take(left_cols, axis=1)
            right_of[rows] = sm.take(right_cols, axis=1)
        start = stop
    offset = _offsets(half)[1]
    window = (offset[None, :] <= search[:, None]) & inside
    # The strongest rail-like ridge of each row's window (beside a warm person the
    # strongest ridge is the person's flank, the rail a weaker one next to it).
    ground = _ground_level(smooth, half, ground_px)
    window &= _rail_like(smooth, left_of, right_of, sign, level_noise, ground)
    masked = np.where(window, response, -np.inf)
    best = masked.argmax(axis=1)
    rows = np.arange(n)
    centre = response[rows, best]
    left = response[rows, np.maximum(best - 1, 0)]
    right = response[rows, np.minimum(best + 1, 2 * half)]
    local_max = (centre >= left) & (centre >= right) & window[rows, best]
    curvature = left - 2.0 * centre + right
    # The parabola's offset where it has a peak (curvature < 0), else 0: divided only there.
    delta = np.zeros(n, dtype=curvature.dtype)  # the band's float32, as the quotient
    np.divide(0.5 * (left - right), curvature, out=delta, where=curvature < 0)
    delta = np.minimum(np.maximum(delta, -0.5), 0.5)
    u = u_pred + ((best - half) + delta) * stretch
    finite = np.isfinite(centre)
    found = local_max & (centre >= threshold) & finite
    u = np.where(found, u, np.nan)
    strength = np.where(finite, centre, 0.0)
    if len(parts) == 1:
        return [RidgeHits(v=v, u=u, strength=strength, found=found)]
    out, start = [], 0
    for p in parts:
        k = slice(start, start + len(p.v))
        out.append(RidgeHits(v=p.v, u=u[k], strength=strength[k], found=found[k]))
        start = k.stop
    return out


@functools.lru_cache(maxsize=64)
def _offsets(half: int) -> tuple[np.ndarray, np.ndarray]:
    """A band's column offsets -half..half as floats, and their distances from its centre
    (integers), read-only: the same few widths every frame."""
    offsets = np.arange(-half, half + 1, dtype=np.float64)
    distance = np.abs(np.arange(2 * half + 1) - half)
    offsets.flags.writeable = False
    distance.flags.writeable = False
    return offsets, distance


@functools.lru_cache(maxsize=256)
def _side_columns(width: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    """Columns d to the left and to the right of each of a band's columns, held at its edges
    (the band's own first or last column beyond them)."""
    cols = np.arange(width)
    left, right = np.maximum(cols - d, 0), np.minimum(cols + d, width - 1)
    left.flags.writeable = False
    right.flags.writeable = False
    return left, right


def _scale_blocks(scales: np.ndarray, offset: int = 0):
    """(scale index, rows) for each scale present: rows a slice where that scale's rows are
    consecutive (the usual case, one block per scale), else an index array; rows counted
    from ``offset``."""
    n = len(scales)
    steps = scales[1:] - scales[:-1]
    if n and count_true(steps < 0) == 0:
        bounds = [0, *(steps.nonzero()[0] + 1).tolist(), n]
        return [(int(scales[a]), slice(a + offset, b + offset)) for a, b in zip(bounds[:-1], bounds[1:])]
    return [(int(s), (scales == s).nonzero()[0] + offset) for s in np.unique(scales)]


def _ground_level(smooth: np.ndarray, half: int, ground_px: np.ndarray | None) -> np.ndarray:
    """Per band row, the level of the ground around the rail: the median of the smoothed
    band within ``ground_px`` of its centre (every 3rd column of the whole band when None:
    a level, cheaply). All rows in one median: the columns outside a row's window are set
    to -inf on the left and +inf on the right, as many of each, which leaves the median of
    the whole row that of its window."""
    if ground_px is None:
        return np.median(smooth[:, ::3], axis=1)
    reach = np.minimum(np.maximum(np.rint(np.asarray(ground_px, dtype=np.float64)), 3), half)
    reach = reach[:, None] if reach.ndim == 1 else np.broadcast_to(reach, (len(smooth),))[:, None]
    outside = _offsets(half)[1][None, :] > reach
    padded = np.where(outside, _padding(half), smooth)  # float32, as the band: the same middle value
    middle = half  # the band is 2 half + 1 wide: the median is the middle value (np.median's, cheaper)
    padded.partition(middle, axis=1)  # in place: padded is this function's own
    return padded[:, middle].astype(np.float64)


@functools.lru_cache(maxsize=64)
def _padding(half: int) -> np.ndarray:
    """-inf left of the band's centre, +inf from it on (see _ground_level)."""
    padding = np.where(np.arange(2 * half + 1) < half, -np.inf, np.inf).astype(np.float32)
    padding.flags.writeable = False
    return padding


def _rail_like(
    smooth: np.ndarray, left: np.ndarray, right: np.ndarray, sign: float, level_noise: np.ndarray, ground: np.ndarray
) -> np.ndarray:
    """Per band pixel: whether a ridge centred there would be a rail lying on ballast:
    darker (brighter) than the ground on BOTH sides (``left``, ``right``: the smoothed band
    2 scales + 1 px away, _SIDE_PX), by at least 3 noise deviations, the less different side
    being at the level of the ground (``ground``, per row).

    Beside a warm person (any bright blob) the second derivative also peaks, on its dark
    flank: there one side is no darker than the centre. In the dark gap between two people
    both sides are far brighter than the ground. A rail right beside a person passes: its
    other side is ballast."""
    # sign * (smooth - left) with sign +-1, one pass fewer: the same numbers.
    if sign > 0:
        dip_left, dip_right = smooth - left, smooth - right
    else:
        dip_left, dip_right = left - smooth, right - smooth
    dip = np.minimum(dip_left, dip_right)
    near_side = np.where(dip_left <= dip_right, left, right)
    ground = ground[:, None]
    noise = level_noise[:, None]
    return (dip >= 3.0 * noise) & (np.abs(near_side - ground) <= np.maximum(0.5 * dip, 2.0 * noise))
