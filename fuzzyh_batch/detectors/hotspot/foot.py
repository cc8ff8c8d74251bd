"""The foot row of a detection to a fraction of a pixel.

The distance estimators measure at the box's bottom edge, so a bias of a tenth of a pixel is
1-2 % of the distance at 900 m. Per image row, the foreground summed across the legs ("mass")
is constant over the legs and zero below the feet; a row the feet cover in part holds that part
of the mass, and optical blur only moves mass across the edge. So the edge lies below the last
fully covered row by the summed mass of the rows under it, in units of a full row::

    bottom = (r0 + 0.5) + sum_{r0 < r <= last + 2} mass(r) / mass_full

with ``r0`` the row above the box's bottom pixel row ``last`` and ``mass_full`` the mean mass
of up to four leg rows ending at ``r0``. Three rows past ``r0`` hold what a blur of up to about
a pixel spreads below the feet.

Each summed row adds its noise, and most of those rows are far from the edge. So the sum is
taken a second time, centred on that first estimate ``b1``: the image rows within one pixel of
it, a row in part by its part inside, everything above taken as covered::

    bottom = (b1 - 1) + sum_r overlap(r, [b1 - 1, b1 + 1]) mass(r) / mass_full

Two rows' worth of noise instead of three, and a blur of up to about 0.7 px still lies within
the span (what lies beyond on one side is nearly what lies beyond on the other).

What makes or breaks this is the background subtracted from each pixel, which the feet hide.
The first build took it from the contrast image of the detector (the frame minus its line
openings), as the smallest of two row sums just below the box, and clipped each row's share to
[0, 1]. Measured against the synthetic truth that was biased by up to +0.3 px for some people
(0.05-0.08 px on average per scenario): the min of two noisy rows and the clipping both push
the edge down; a row of the window also served as background; and the openings' background
itself changes right at the feet, because a person inside the opening windows raises it (the
contrast under the legs is lower than just below them) and because the windows reach out to
stripes and rails some pixels away. So here the background is modelled on the grey image
itself, locally: ``background(r, c) = a_r + b_c`` fitted by median polish to the pixels around
the feet that the person cannot cover (the rows below the window, and a few columns either side
of the box), leaving out pixels of other warm objects (a nearer person whose head is just below
these feet in the image) and rows below where such an object begins. Row terms take up
horizontal stripes of the ground (sleepers, field edges), column terms rails, ballast edges and
the camera's column noise. The legs' columns are weighted by their contrast (a matched filter
across the legs).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

ROWS_ABOVE = 1  # r0 = last - ROWS_ABOVE: the last row taken as fully covered
ROWS_BELOW = 2  # the window ends at last + ROWS_BELOW (blur of up to about a pixel)
FULL_ROWS = 4  # at most this many leg rows, ending at r0, give the full row's mass
BACKGROUND_ROWS = 4  # rows below the window the background is fitted on
SIDE_COLUMNS = 8  # columns either side of the box the row terms come from
SIDE_GAP = 1  # columns between the box and those (blur of the body)
RISE_SIGMAS = 3.0  # a background row this many noise sigmas above the rows before it is another object
POLISH_ROUNDS = 1
LEG_LEVEL = 0.5  # leg columns: at least this fraction of the warmest column of the row above the feet
CENTRED_HALF_WIDTH = 1.0  # pixels: the second sum covers the rows within this of the first edge
MAX_SHIFT = 2.0  # pixels: the most a sub-pixel correction moves the box edge (the window reaches 2 rows below)
# Patch rows whose contrast is looked at: the row r0 and the background rows below the window.
_PATCH_ROWS = np.arange(FULL_ROWS + ROWS_ABOVE + ROWS_BELOW + BACKGROUND_ROWS)
_TO_PIXELS = np.array([0.5, 0.5, 0.5, -0.5])  # pixel-edge box to its first column and row, one past its last column, and its last row
_DILATE_3X3 = np.ones((3, 3), dtype=np.uint8)
CONTRAST_ROWS = np.r_[FULL_ROWS - 1, FULL_ROWS + ROWS_ABOVE + ROWS_BELOW : FULL_ROWS + ROWS_ABOVE + ROWS_BELOW + BACKGROUND_ROWS]


@dataclass(frozen=True)
class FootContext:
    """What the refinement needs of one image searched by the detector."""

    grey: np.ndarray  # the image searched
    contrast: np.ndarray  # unsmoothed contrast above the background (the detector's top-hat)
    labels: np.ndarray  # the detector's blob labels
    candidate: np.ndarray  # per label: the blob holds a seed (a warm object, not background clutter)
    noise_px: float  # noise sigma of one pixel of ``contrast``, grey levels


def refine_bottoms(ctx: FootContext, box: np.ndarray) -> np.ndarray:
    """The bottom edge of each box (pixel-edge coordinates, pixel centres at integers) to a
    fraction of a pixel; boxes whose feet cannot be measured (too short, at the image border,
    something as warm right under them) keep their edge. All boxes at once: one patch of
    rows x columns around each box's feet, padded to the widest."""
    out = np.array(box[:, 3], dtype=np.float64)
    if len(box) == 0:
        return out
    h, w = ctx.grey.shape[:2]
    c0, top, c1, last = ((box + _TO_PIXELS).astype(int)).T  # box columns c0 .. c1 - 1, rows top .. last
    r0 = last - ROWS_ABOVE
    full_rows = np.minimum(np.maximum((0.4 * (last - top + 1)).astype(int) - 2, 1), FULL_ROWS)  # legs: the lower 0.44 of a person
    fits = (r0 - full_rows + 1 > top) & (last + ROWS_BELOW + BACKGROUND_ROWS < h) & (c1 > c0)
    idx = np.flatnonzero(fits)
    if len(idx) < len(box):
        if len(idx) == 0:
            return out
        c0, c1, r0, full_rows = c0[idx], c1[idx], r0[idx], full_rows[idx]
    n = len(idx)

    # Patch rows j = 0 .. R-1 are image rows r0 - FULL_ROWS + 1 + j: the full rows end at
    # j = FULL_ROWS - 1 (r0), the window follows, then the background rows.
    first_bg = FULL_ROWS + ROWS_ABOVE + ROWS_BELOW
    rows_n = first_bg + BACKGROUND_ROWS
    j = _PATCH_ROWS
    rows = r0[:, None] + (j - (FULL_ROWS - 1))
    row_ok = j >= (FULL_ROWS - full_rows)[:, None]
    box_w = (c1 - c0)[:, None]
    k = np.arange(int(box_w.max()) + 2 * (SIDE_GAP + SIDE_COLUMNS))
    cols = (c0 - (SIDE_GAP + SIDE_COLUMNS))[:, None] + k
    col_ok = (k < box_w + 2 * (SIDE_GAP + SIDE_COLUMNS)) & (cols >= 0) & (cols < w)
    in_box = (k >= SIDE_GAP + SIDE_COLUMNS) & (k < box_w + (SIDE_GAP + SIDE_COLUMNS))
    side = col_ok & ((k < SIDE_COLUMNS) | (k >= box_w + (SIDE_COLUMNS + 2 * SIDE_GAP)))
    # Rows are inside the image but for the top of a short person's patch (its rows there are not used).
    flat = (np.maximum(rows, 0) * w)[:, :, None] + np.minimum(np.maximum(cols, 0), w - 1)[:, None, :]  # n x R x W
    grey = ctx.grey.reshape(-1)[flat].astype(np.float32)
    labels = ctx.labels.reshape(-1)[flat]
    # The contrast of the row r0 and of the rows below the window, within the box.
    contrast = ctx.contrast.reshape(-1)[flat[:, CONTRAST_ROWS]].astype(np.float32) * in_box[:, None, :]

    # The legs: the box's columns at least half as warm as the warmest in row r0.
    reference = contrast[:, 0, :]
    legs = in_box & (reference >= LEG_LEVEL * reference.max(axis=1, keepdims=True)) & (reference > 0)
    # Rows below the window are background down to where a nearer warm object begins.
    below = (contrast[:, 1:, :] * legs[:, None, :]).sum(axis=2)
    rise = RISE_SIGMAS * ctx.noise_px * np.sqrt(legs.sum(axis=1))
    running_min = np.minimum.accumulate(below, axis=1)
    rising = np.zeros(below.shape, dtype=bool)
    rising[:, 1:] = below[:, 1:] > running_min[:, :-1] + rise[:, None]
    background_row = np.zeros((n, rows_n), dtype=bool)
    background_row[:, first_bg:] = ~np.logical_or.accumulate(rising, axis=1)
    # Pixels of another detected blob (a nearer person just below) are neither background nor feet.
    own = labels[np.arange(n), FULL_ROWS - 1, np.argmax(reference, axis=1)]
    other = ctx.candidate[labels] & (labels != own[:, None, None])
    if np.count_nonzero(other):  # (cheaper than .any() on these small arrays)
        other = _dilated(other)  # and its blurred rim

    valid = row_ok[:, :, None] & col_ok[:, None, :]
    known = valid & (background_row[:, :, None] | side[:, None, :]) & ~other
    leg_known = (known[:, first_bg:, :].any(axis=1) | ~legs).all(axis=1)
    row_term, col_term = _median_polish(grey, known)
    foreground = np.where(other | ~valid, 0.0, grey - row_term[:, :, None] - col_term[:, None, :])
    full_row = row_ok & (j[None, :] < FULL_ROWS)
    full_count = full_row.sum(axis=1)
    weights = np.maximum((foreground * full_row[:, :, None]).sum(axis=1) / full_count[:, None], 0.0) * legs
    total = weights.sum(axis=1)
    mass = (foreground * weights[:, None, :]).sum(axis=2) / np.maximum(total, 1e-12)[:, None]
    full = (mass * full_row).sum(axis=1) / full_count
    tail = mass[:, FULL_ROWS:first_bg].sum(axis=1)
    full_or_one = np.where(full > 0, full, 1.0)
    first = r0 + 0.5 + tail / full_or_one
    # Again over the image rows within CENTRED_HALF_WIDTH of that first edge only, a row by the
    # part of it inside: everything above is covered, everything below empty.
    start, stop = first - CENTRED_HALF_WIDTH, first + CENTRED_HALF_WIDTH
    inside = np.maximum(np.minimum(rows + 0.5, stop[:, None]) - np.maximum(rows - 0.5, start[:, None]), 0.0)
    covered = np.where(row_ok, mass, full[:, None])  # rows above a short person's full rows are full
    bottom = start + (covered * inside).sum(axis=1) / full_or_one
    # No falling edge under the box (something else goes on below: a nearer person), or one
    # more than a pixel from the box's edge (the legs do not end in one edge: not this model).
    ok = leg_known & (total > 0) & (full > 0) & (mass[:, first_bg - 1] <= 0.5 * full)
    ok &= np.abs(bottom - out[idx]) <= MAX_SHIFT
    out[idx[ok]] = bottom[ok]
    return out


def _dilated(mask: np.ndarray) -> np.ndarray:
    """Each patch's mask (patches x rows x columns) grown by one pixel in the 8 directions,
    within the patch: one 3 x 3 dilation of the patches stacked into one image, an empty row
    after each keeping it from reaching into the next patch (one OpenCV call costs less
    than the half dozen NumPy ORs of shifted views it replaces)."""
    n, rows, cols = mask.shape
    stacked = np.zeros((n, rows + 1, cols), dtype=np.uint8)
    stacked[:, :rows] = mask
    grown = cv2.dilate(stacked.reshape(n * (rows + 1), cols), _DILATE_3X3)
    return grown.reshape(n, rows + 1, cols)[:, :rows].view(bool)


def _median_polish(values: np.ndarray, known: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row and column terms a_r + b_c of each patch (values: patches x rows x columns) fitted
    to its known entries by Tukey's median polish (robust to a rail or a stray warm pixel
    among them)."""
    cols = _masked_median(values, known, axis=1)  # the first round's terms start at 0
    rows = _masked_median(values - cols[:, None, :], known, axis=2)
    for _ in range(POLISH_ROUNDS - 1):
        cols += _masked_median(values - rows[:, :, None] - cols[:, None, :], known, axis=1)
        rows += _masked_median(values - rows[:, :, None] - cols[:, None, :], known, axis=2)
    return rows, cols


def _masked_median(values: np.ndarray, mask: np.ndarray, axis: int) -> np.ndarray:
    """Median along ``axis`` (1 or 2) of the entries where ``mask`` is set (in float64); 0
    where none is."""
    data = np.where(mask, values, np.inf)
    data.sort(axis=axis)  # the entries left out last
    n = mask.sum(axis=axis)
    # With no entry (n = 0) low is -1, a valid index whose value np.where below discards;
    # high = n // 2 never passes the last entry (n is at most the axis' length).
    low, high = (n - 1) // 2, n // 2
    # The two middle entries picked by plain indexing (take_along_axis costs more than the
    # arithmetic at these sizes: a few patches of some hundred entries).
    patch = np.arange(data.shape[0])[:, None]
    other = np.arange(data.shape[3 - axis])[None, :]
    pair = (data[patch, low, other], data[patch, high, other]) if axis == 1 else (data[patch, other, low], data[patch, other, high])
    med = np.add(pair[0], pair[1], dtype=np.float64)  # in float64: exact
    med *= 0.5
    return np.where(n > 0, med, 0.0)
