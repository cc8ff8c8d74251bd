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
SIDE_COLUMNS = 4  # columns either side of the box the row terms come from
SIDE_GAP = 1  # columns between the box and those (blur of the body)
RISE_SIGMAS = 3.0  # a background row this many noise sigmas above the rows before it is another object
POLISH_ROUNDS = 3


@dataclass(frozen=True)
class FootContext:
    """What the refinement needs of one image searched by the detector."""

    grey: np.ndarray  # the image searched
    contrast: np.ndarray  # unsmoothed contrast above the background (the detector's top-hat)
    warm: np.ndarray  # uint8 mask of the pixels above the grow threshold (before the local-peak test)
    labels: np.ndarray  # the detector's blob labels
    candidate: np.ndarray  # per label: the blob holds a seed (a warm object, not background clutter)
    noise_px: float  # noise sigma of one pixel of ``contrast``, grey levels


def refine_bottoms(ctx: FootContext, box: np.ndarray) -> np.ndarray:
    """The bottom edge of each box (pixel-edge coordinates, pixel centres at integers) to a
    fraction of a pixel; boxes whose feet cannot be measured (too short, at the image border,
    something as warm right under them) keep their edge."""
    out = box[:, 3].astype(np.float64).copy()
    for i, (x1, y1, x2, y2) in enumerate(box):
        bottom = _refine(ctx, int(x1 + 0.5), int(x2 + 0.5), int(y1 + 0.5), int(y2 - 0.5))
        if bottom is not None:
            out[i] = bottom
    return out


def _refine(ctx: FootContext, c0: int, c1: int, top: int, last: int) -> float | None:
    h, w = ctx.grey.shape[:2]
    r0 = last - ROWS_ABOVE
    full_rows = int(max(1, min(FULL_ROWS, np.floor(0.4 * (last - top + 1)) - 2)))  # legs: the lower 0.44 of a person
    ra, rb = r0 - full_rows + 1, last + ROWS_BELOW + BACKGROUND_ROWS + 1
    ca, cb = max(0, c0 - SIDE_GAP - SIDE_COLUMNS), min(w, c1 + SIDE_GAP + SIDE_COLUMNS)
    if ra <= top or rb > h or c1 <= c0:
        return None
    first_bg = full_rows + ROWS_ABOVE + ROWS_BELOW  # patch row of the first background row
    contrast = ctx.contrast[ra:rb, c0:c1].astype(np.float64)
    reference = contrast[full_rows - 1]
    legs = reference >= 0.5 * reference.max()
    # Rows below the window are background down to where a nearer warm object begins.
    below = contrast[first_bg:, legs].sum(axis=1)
    rise = RISE_SIGMAS * ctx.noise_px * np.sqrt(legs.sum())
    running_min = np.minimum.accumulate(below)
    starts = np.flatnonzero(below[1:] > running_min[:-1] + rise)
    background_rows = int(starts[0]) + 1 if len(starts) else len(below)

    patch = ctx.grey[ra:rb, ca:cb].astype(np.float64)
    objects = ctx.candidate[ctx.labels[ra:rb, ca:cb]]
    other = _other_objects(ctx.warm[ra:rb, ca:cb], objects, full_rows + ROWS_ABOVE, c0 - ca, c1 - ca)
    cols = np.arange(ca, cb)
    side = (cols < c0 - SIDE_GAP) | (cols >= c1 + SIDE_GAP)
    known = np.zeros(patch.shape, dtype=bool)
    known[first_bg : first_bg + background_rows] = True
    known[:, side] = True
    known &= ~other
    leg_cols = np.zeros(len(cols), dtype=bool)
    leg_cols[c0 - ca : c1 - ca] = legs
    if not known[first_bg:, leg_cols].any(axis=0).all():
        return None  # a leg column without any background below it
    row_term, col_term = _median_polish(patch, known)
    foreground = patch - row_term[:, None] - col_term[None, :]
    foreground[other] = 0.0  # another object's pixels are not these feet
    legs_fg = foreground[:, leg_cols]
    weights = np.clip(legs_fg[:full_rows].mean(axis=0), 0.0, None)
    if weights.sum() <= 0:
        return None
    mass = legs_fg @ (weights / weights.sum())
    full = mass[:full_rows].mean()
    if full <= 0 or mass[first_bg - 1] > 0.5 * full:
        return None  # no falling edge under the box: something else goes on below
    return r0 + 0.5 + float(mass[full_rows:first_bg].sum() / full)


def _other_objects(warm: np.ndarray, objects: np.ndarray, own_rows: int, c0: int, c1: int) -> np.ndarray:
    """Warm pixels of the patch that belong to another object: connected parts of the warm
    mask that touch a detected blob (``objects``) but not the person's own legs (the first
    ``own_rows`` rows of the box's columns). Warm background (a ballast bed) is no object."""
    if not objects.any():
        return np.zeros(warm.shape, dtype=bool)
    count, parts = cv2.connectedComponents(warm, connectivity=8)
    is_object = np.zeros(count, dtype=bool)
    is_object[parts[objects]] = True
    is_object[parts[:own_rows, c0:c1]] = False
    is_object[0] = False
    return is_object[parts]


def _median_polish(values: np.ndarray, known: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row and column terms a_r + b_c fitted to the known entries by Tukey's median polish
    (robust to a rail or a stray warm pixel among them)."""
    rows = np.zeros(values.shape[0])
    cols = np.zeros(values.shape[1])
    for _ in range(POLISH_ROUNDS):
        cols += _masked_median(values - rows[:, None] - cols[None, :], known, axis=0)
        rows += _masked_median(values - rows[:, None] - cols[None, :], known, axis=1)
    return rows, cols


def _masked_median(values: np.ndarray, mask: np.ndarray, axis: int) -> np.ndarray:
    """Median along ``axis`` of the entries where ``mask`` is set; 0 where none is."""
    data = np.where(mask, values, np.inf)
    data.sort(axis=axis)
    n = mask.sum(axis=axis)
    lo = np.maximum(n - 1, 0) // 2
    hi = n // 2
    take = lambda k: np.take_along_axis(data, np.expand_dims(k, axis), axis=axis).squeeze(axis)  # noqa: E731
    med = 0.5 * (take(lo) + take(np.minimum(hi, data.shape[axis] - 1)))
    return np.where(n > 0, med, 0.0)
