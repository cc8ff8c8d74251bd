"""``hotspot``: warm people against the night background, without a model.

Per frame (all vectorised OpenCV/numpy; docs/detectors.md has the details):

1. grey image I (colour converted, black-hot inverted; 8- or 16-bit as is);
2. background B = max of the grey openings of I by a horizontal line wider than a person and
   a vertical line taller than one; contrast C = I - B, box-smoothed (a matched filter);
3. noise: offset = median of C, sigma = median - 15.87th percentile (the lower half is free
   of warm objects);
4. hysteresis: blob pixels have C > offset + grow_sigma * sigma and at least local_level of
   the local peak contrast; a closing joins head and body; a blob is kept when it holds a
   seed above max(threshold_sigma * sigma, min_contrast * the frame's grey range);
5. blobs holding several people are split: side by side between separate warm cores,
   one behind the other at a narrow row;
6. box = the blob's pixels at extent_level of its peak; filters on height, area, aspect and
   fill, and optionally on the height a person has at that row (calibration marks);
7. score = sqrt(s_contrast * s_shape) in [0, 1].

Steps 2-7 run on the frame and, for large people, on its halvings (levels.py); where people
touch each other in a row, the coarsest halving holding a person-sized blob that is no person
is searched once more as the crowd level (the vertical opening alone as background, blobs
split along paths inside them), which replaces the fragments the levels found of them.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from pydantic import Field, model_validator

from fuzzyh_batch.detectors.boxes import to_frame
from fuzzyh_batch.detectors.hotspot.foot import FootContext, refine_bottoms
from fuzzyh_batch.detectors.hotspot.levels import (
    COARSE_SMALLEST_PX,
    LEVEL_FILL,
    assemble_fragments,
    halve,
    level_count,
    merge_levels,
)
from fuzzyh_batch.detectors.hotspot.workspace import Workspace
from fuzzyh_batch.detectors.longrange import LongRange, LongRangeParams
from fuzzyh_batch.detectors.track import MarksFile, TrackProfile, load_track_marks
from fuzzyh_batch.errors import StageError
from fuzzyh_batch.params import StageParams
from fuzzyh_batch.readers.palette import OVERLAY_DISTANCE, PALETTE_NAMES, decode_colour
from fuzzyh_batch.types import Detections, Frame, Rails

CORE_FRACTION = 0.15  # a core holds at least this fraction of the blob's largest core (a head or an arm less)
UPRIGHT = 1.5  # least height / width of a person cut from a blob by the calibration
LEG_ROW_LEVEL = 0.6  # on the frame, a row below a box is a leg row with this fraction of the contrast of the box's bottom row
MIN_SPLIT_AREA = 16  # blobs smaller than this (pixels) hold one person at most
MAX_PARTS = 16  # most people one blob is split into
ROI_MARGIN = 16  # pixels around the seeds in which blobs are first looked for (4x more while one reaches beyond)
# The noise and the grey range are estimated on every n-th row and column, n such that the
# sample holds at least this many pixels (n = 4 and 8 on 640x480): on a smaller image, or a
# halving, a coarser grid leaves too few pixels for its tail percentiles, and the thresholds
# then move with where the grid falls (on a 320x240 photo the 1st-99th percentile range of
# 1200 pixels was 218 on it and 198 on its mirror image).
NOISE_SAMPLE = 19200
RANGE_SAMPLE = 4800
TYPICAL_ASPECT = 2.5  # height / width of a standing person
ASPECT_SPREAD = 0.6  # log-normal spread of the aspect prior
HEIGHT_SPREAD = 0.35  # log-normal spread of the height prior (calibration)


class HotspotParams(StageParams):
    polarity: Literal["white-hot", "black-hot"] = Field(
        "white-hot", description="how warm shows in the image: bright (white-hot) or dark (black-hot), as the readers' normalize.polarity"
    )
    palette: Literal["auto", *PALETTE_NAMES] = Field(  # type: ignore[valid-type]
        "auto",
        description="colour frames: the false-colour palette they were saved with, decoded back to temperatures "
        "(auto = the closest known palette, or grey for grey frames)",
    )
    palette_stops: list[tuple[int, int, int]] | None = Field(
        None, min_length=2, description="colour frames: a palette of your own, RGB colours from cold to hot (overrides palette)"
    )
    overlay_distance: float = Field(
        OVERLAY_DISTANCE,
        ge=0,
        description="false-colour frames: pixels this far (RGB levels) from every palette colour are text or logos "
        "drawn over the scene and are filled in from around them (0 = off)",
    )
    use_raw: bool = Field(
        False, description="detect on Frame.raw (e.g. 16-bit counts) when the reader kept it, instead of the normalised image"
    )
    smooth_px: int = Field(3, ge=1, le=7, description="side of the box filter applied first, pixels (1 = none)")
    background_width_px: int = Field(
        31, ge=3, description="length of the horizontal line of the background opening, pixels; more than the widest person"
    )
    background_height_px: int = Field(
        81, ge=3, description="length of the vertical line of the background opening, pixels; more than the tallest person"
    )
    local_px: int = Field(15, ge=3, description="side of the square of local_level, pixels")
    local_level: float = Field(
        0.4,
        ge=0,
        lt=1,
        description="a blob's pixels have at least this fraction of the highest contrast within local_px: "
        "keeps a person standing on a warm ballast bed apart from it",
    )
    coarse_local_level: float = Field(
        0.2,
        ge=0,
        lt=1,
        description="local_level on the halved images that find large people (their legs may be a third as warm as the face)",
    )
    threshold_sigma: float = Field(5.0, gt=0, description="seed threshold on the contrast, robust noise sigmas")
    grow_sigma: float = Field(
        2.5,
        gt=0,
        description="a blob extends over connected pixels with at least this contrast, robust noise sigmas "
        "(and at least grow_sigma / threshold_sigma of the contrast floor)",
    )
    min_contrast: float = Field(
        0.35,
        ge=0,
        description="least peak contrast of a blob, fraction of the frame's robust grey range (1st to 99th percentile); "
        "rejects faint clutter such as ballast edges (0 = off)",
    )
    coarse_min_contrast: float = Field(
        0.5,
        ge=0,
        description="min_contrast on the halved images that find large people: a person near enough to be that "
        "large is far warmer than the ground, clutter of that size (a ballast bed between near rails) is not",
    )
    min_noise: float = Field(
        0.5, gt=0, description="least noise sigma assumed, grey levels of the image; guards noise-free frames"
    )
    close_px: int = Field(3, ge=1, description="side of the closing that joins head and body, pixels (1 = none)")
    core_level: float = Field(
        0.7,
        gt=0,
        le=1,
        description="split a blob between its separate parts above this fraction of its peak contrast "
        "(people side by side); 1 = never split",
    )
    split_ratio: float = Field(
        0.45,
        ge=0,
        lt=1,
        description="split a blob at a row at most this fraction as wide as the widest rows above and below it "
        "(people standing one behind the other); 0 = never split",
    )
    extent_level: float = Field(
        0.5, gt=0, lt=1, description="a blob's box spans its pixels with at least this fraction of its peak contrast"
    )
    min_height_px: float = Field(3.0, ge=1, description="least box height, pixels")
    max_height_px: float = Field(
        480.0, gt=0, description="greatest box height, frame pixels; people up to this tall are searched for on halved images"
    )
    min_area_px: int = Field(3, ge=1, description="least blob area, pixels")
    min_aspect: float = Field(1.2, gt=0, description="least box height / width (people stand upright; a lamp is round)")
    max_aspect: float = Field(8.0, gt=0, description="greatest box height / width")
    min_fill: float = Field(0.45, ge=0, le=1, description="least blob area / box area (fraction)")
    shape_min_px: float = Field(
        16.0,
        gt=0,
        description="blobs at least this tall (frame pixels; on the halved images every blob) are "
        "large enough to show a person's shape and must also pass large_min_aspect, large_max_aspect, "
        "max_head_width and max_fill",
    )
    large_min_aspect: float = Field(
        1.5, gt=0, description="least height / width of a large blob: lamps, windows and engines are squat, people upright"
    )
    large_max_aspect: float = Field(
        6.0, gt=0, description="greatest height / width of a large blob: posts, pipes and colour scales are thinner than people"
    )
    max_head_width: float = Field(
        0.85,
        gt=0,
        le=1,
        description="a large blob's top sixth (a head) is at most this fraction as wide as its widest quarter of rows (medians): "
        "rejects windows, panels and colour scales, as wide at the top as anywhere",
    )
    max_fill: float = Field(0.95, gt=0, le=1, description="greatest blob area / box area of a large blob: a person is no rectangle")
    min_score: float = Field(0.0, ge=0, le=1, description="detections scoring below this are dropped (score in [0, 1])")
    calibration: MarksFile | None = Field(
        None,
        description="rail marks or calibration file: bounds the box height by the height a person has at that image row",
    )
    person_height_m: float = Field(1.75, gt=0, description="height of a person for the calibration bound, metres")
    height_range: tuple[float, float] = Field(
        (0.4, 1.8),
        description="with calibration: box height allowed between these multiples of the expected person height (factors)",
    )
    stack_ratio: float = Field(
        1.35,
        gt=1,
        description="with calibration: a blob this many times taller than a person at its bottom row is two people "
        "one behind the other, cut where the near one ends (factor)",
    )
    crowds: bool = Field(
        True,
        description="when large people are in view, search the coarsest image again for people touching each other "
        "in a row, of whom the levels found only fragments (see docs/detectors.md, Crowds)",
    )
    crowd_extent_level: float = Field(
        0.3, gt=0, lt=1, description="crowd search: a box spans its part's pixels with at least this fraction of its peak contrast"
    )
    label: str = Field("person", min_length=1, description="label given to every detection")
    long_range: LongRangeParams = Field(
        default_factory=LongRangeParams,
        description="look closer along the far track (see docs/detectors.md); calibration defaults to this detector's",
    )

    @model_validator(mode="after")
    def _consistent(self):
        if self.grow_sigma > self.threshold_sigma:
            raise ValueError("grow_sigma must not exceed threshold_sigma")
        if self.min_aspect >= self.max_aspect:
            raise ValueError("min_aspect must be less than max_aspect")
        if self.min_height_px >= self.max_height_px:
            raise ValueError("min_height_px must be less than max_height_px")
        if not 0 < self.height_range[0] < self.height_range[1]:
            raise ValueError("height_range must be [low, high] with 0 < low < high")
        return self


class HotspotDetector:
    """The ``hotspot`` detector stage (see the module docstring for the method)."""

    def __init__(self, params: HotspotParams | None = None):
        self.params = p = params or HotspotParams()
        marks = load_track_marks(p.calibration) if p.calibration is not None else None
        self.profile = TrackProfile.from_marks(marks) if marks is not None else None
        lr_marks = None if p.long_range.calibration is not None else marks
        self.long_range = LongRange(p.long_range, lr_marks)
        self._kernel_sets: dict[float, _Kernels] = {}
        self._work = Workspace()
        self._pitch_px = 0.0  # this frame's camera pitch offset (its rails hint's), for the calibration bound

    def _kernels(self, scale: float) -> "_Kernels":
        """The filter windows for an image enlarged ``scale`` times. The smoothing and the
        background lines cover the same part of the scene as on the frame (the noise is
        averaged as much, the lines still exceed a person); the closing, the local-peak window
        and the size limits stay in pixels of the enlarged image: that is how a crop separates
        and finds people ``scale`` times smaller."""
        key = round(float(scale), 3)
        if key not in self._kernel_sets:
            p = self.params
            close = p.close_px
            self._kernel_sets[key] = _Kernels(
                smooth=_odd(p.smooth_px * scale) if p.smooth_px > 1 else 1,
                wide=np.ones((1, _odd(p.background_width_px * scale)), dtype=np.uint8),
                tall=np.ones((_odd(p.background_height_px * scale), 1), dtype=np.uint8),
                local=np.ones((p.local_px, p.local_px), dtype=np.uint8),
                close=np.ones((close, close), dtype=np.uint8) if close > 1 else None,
            )
        return self._kernel_sets[key]

    def detect(self, frame: Frame, rails_hint: Rails | None) -> Detections:
        image = frame.raw if self.params.use_raw and frame.raw is not None else frame.image
        grey = self._grey(image, frame)
        floor = self.params.min_contrast * _robust_range(grey)
        # A moving train's camera pitches by a few pixels from frame to frame; the calibration's
        # person height at a row holds at that row less the frame's offset, when the rails carry it.
        offset = rails_hint.pitch_offset_px if rails_hint is not None else None
        self._pitch_px = 0.0 if offset is None else float(offset)

        def detect_array(array: np.ndarray, origin: tuple[float, float], scale: float) -> Detections:
            return self.detect_array(array, origin, scale, floor)

        full = self._levels(grey, floor)
        return self.long_range.detect(grey, rails_hint, full, detect_array)

    def _levels(self, grey: np.ndarray, floor: float) -> Detections:
        """Detections on the frame and its halvings (see levels.py), one per person."""
        p = self.params
        coarse_floor = floor * p.coarse_min_contrast / p.min_contrast if p.min_contrast > 0 else 0.0
        largest = LEVEL_FILL * p.background_height_px
        count = level_count(p.max_height_px, largest, grey.shape[0], COARSE_SMALLEST_PX)
        found, image, crowd_level = [], grey, None
        for k in range(count):
            scale = 0.5**k
            band = (p.min_height_px if k == 0 else COARSE_SMALLEST_PX, min(largest, p.max_height_px * scale))
            local = p.local_level if k == 0 else p.coarse_local_level
            dets, tallest, rejected = self._search(
                image, (0.0, 0.0), scale, floor, 1.0, band, None, local, k > 0, None if k == 0 else coarse_floor
            )
            found.append(dets)
            if k > 0 and rejected > 0:
                crowd_level = (image, k, band)
            # The next level takes people from COARSE_SMALLEST_PX of its pixels, twice as many
            # of this one's; such a person leaves a blob at least that tall here (its torso and
            # legs if not the whole of it). Without one, there is nothing to look for there.
            if k + 1 == count or tallest < 2 * COARSE_SMALLEST_PX:
                break
            image = halve(image)
        merged = merge_levels(found)
        # Large people in view, and a warm region of a person's size on a halved image that
        # is no person: it may be people touching each other in a row, taken apart by the
        # background. The crowd level is the coarsest image showing one (not merely the
        # coarsest searched: whether a last, smaller halving is searched, and holds a
        # rejected blob, turns on a few pixels of the tallest blob of the one before).
        if p.crowds and crowd_level is not None:
            image, k, band = crowd_level
            merged = assemble_fragments(merged, self._crowd_search(image, k, floor, coarse_floor, band))
        return merged

    def _crowd_search(self, image: np.ndarray, k: int, floor: float, coarse_floor: float, band) -> Detections:
        """The crowd level: a halved image (level ``k``, the coarsest with a blob as tall as
        its band takes that is no person) searched again, for people who
        touch each other in a row (a group, a crowd behind a bench). The horizontal opening
        takes such a row for background and the levels see only heads and limbs; here the
        background is the vertical opening alone (what is above and below them), a blob holding
        several warm cores is split between them along paths inside it, and a box spans the
        pixels above ``crowd_extent_level`` of its part's peak (a body is about half as warm
        as the face). What it finds counts only where the levels saw no more of it than
        fragments (levels.assemble_fragments)."""
        p = self.params
        # Only people large on this image (twice the least the levels take here): without
        # the horizontal line a small person melts into the warm ground under the feet, and
        # the box that makes would pass for the person whose fragment the levels found
        # (held-out approach seed 31, frame 890: a person 14 px tall at 609 m, boxed 28 px).
        large = (2 * COARSE_SMALLEST_PX, band[1])
        return self._search(
            image, (0.0, 0.0), 0.5**k, floor, 1.0, large, p.crowd_extent_level, p.coarse_local_level, True, coarse_floor, crowd=True
        )[0]

    def _grey(self, image: np.ndarray, frame: Frame) -> np.ndarray:
        p = self.params
        if image.ndim == 3:
            if image.shape[2] == 1:
                image = image[:, :, 0]
            elif image.shape[2] in (3, 4):
                if image.shape[2] == 4:
                    image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
                if image.dtype == np.uint8:
                    return decode_colour(image, p.palette, p.palette_stops, p.overlay_distance)  # white-hot by construction
                image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
            else:
                raise StageError(f"hotspot: frame {frame.index} of {frame.recording}: unsupported image shape {image.shape}")
        if image.dtype not in (np.uint8, np.uint16, np.float32):
            image = image.astype(np.float32)
        if self.params.polarity == "black-hot":
            image = cv2.bitwise_not(image) if image.dtype != np.float32 else -image
        return image

    def detect_array(
        self,
        grey: np.ndarray,
        origin: tuple[float, float],
        scale: float,
        floor: float = 0.0,
        *,
        kernel_scale: float | None = None,
        band: tuple[float, float] | None = None,
        extent: float | None = None,
        local_level: float | None = None,
        coarse: bool = False,
    ) -> Detections:
        """Detections in a grey image that is the crop of the frame at ``origin`` enlarged
        ``scale`` times (see boxes.to_frame), in frame pixels. ``floor`` is the least peak
        contrast of a blob, grey levels. ``kernel_scale`` scales the smoothing and background
        lines (default ``scale``: an enlarged crop sees the scene as the frame does; 1 on a
        halved image, whose lines then span twice as much of the scene); ``band`` bounds the
        box height in pixels of this image (default min_height_px..max_height_px); ``extent``
        replaces extent_level."""
        return self._search(grey, origin, scale, floor, kernel_scale, band, extent, local_level, coarse)[0]

    def _search(
        self, grey, origin, scale, floor, kernel_scale, band, extent, local_level, coarse, seed_floor=None, crowd=False
    ) -> tuple[Detections, float, int]:
        """detect_array's work; also the height of the tallest candidate blob (pixels of
        ``grey``) and how many of the blobs measured as tall as ``band`` takes are no detection. ``seed_floor`` (default ``floor``) raises only the peak a blob needs, not
        the level it grows down to (a large person's legs are cooler than the face).
        ``crowd``: the crowd level's background and split (see _crowd_search)."""
        p = self.params
        kernels = self._kernels(scale if kernel_scale is None else kernel_scale)
        tophat = self._tophat(grey, kernels, crowd)
        contrast, unit = self._smoothed(tophat, kernels.smooth)
        sigma, offset = self._noise(contrast, unit)
        # Seeds need threshold_sigma and the contrast floor; growing needs grow_sigma and the
        # floor scaled alike (a faint textured background then stays out of every blob).
        seed_level = max(offset + p.threshold_sigma * sigma, (floor if seed_floor is None else seed_floor) * unit)
        grow_level = max(offset + p.grow_sigma * sigma, floor * unit * p.grow_sigma / p.threshold_sigma)
        seeds = cv2.compare(contrast, _below(seed_level, contrast), cv2.CMP_GT, dst=self._work.array("seeds", contrast.shape, np.uint8))
        grown = self._grow(tophat, contrast, _below(grow_level, contrast), seeds, kernels, p.local_level if local_level is None else local_level)
        if grown is None:
            return Detections(), 0.0, 0
        labels, candidate, points = grown
        band = (p.min_height_px, p.max_height_px) if band is None else band
        # Blobs too short for a box that passes are not measured (no box, nor a part split
        # off, is taller than its blob), up to the height that decides on the next level.
        found = self._blobs(
            tophat, contrast, points, labels, candidate, origin, scale, p.extent_level if extent is None else extent, coarse,
            min(band[0], 2 * COARSE_SMALLEST_PX), crowd,
        )
        if found is None:
            return Detections(), 0.0, 0
        box, area, body, peak, head = found
        feet = FootContext(grey, tophat, labels, candidate, sigma / unit * kernels.smooth)
        tallest = float((box[:, 3] - box[:, 1]).max()) if len(box) else 0.0
        dets = self._select(box, area, body, (peak - offset) / sigma, head, origin, scale, feet, band, coarse)
        # Every detection comes from a box as tall as the band takes: the rest of those are no person.
        return dets, tallest, int(np.count_nonzero(box[:, 3] - box[:, 1] >= band[0])) - len(dets)

    def _grow(self, tophat, contrast, warm_level, seeds, kernels, local_level):
        """The blobs: connected pixels that are warm (``contrast`` above ``warm_level``) and at
        least ``local_level`` of the highest contrast within ``local_px`` (in the unsmoothed
        contrast, which keeps the valleys: a person must not melt into a warm but much less
        warm ballast bed under the feet, nor into a neighbour a pixel or two away), closed by
        ``close_px`` (head and body joined). Returns the blob labels (image-sized, 0 outside blobs), which labels are
        candidates (hold a ``seeds`` pixel) and the blob pixels (x, y, in raster order); None
        without seeds.

        Only candidates matter and they are found near the seeds, which are few: the work is
        done in a window around the seeds, made larger until no candidate touches its inner
        edges (a blob reaching beyond it). That gives the candidates the whole image would,
        for a fraction of the cost; blobs without seeds elsewhere are not labelled."""
        seed_points = cv2.findNonZero(seeds)  # few: faster than the bounding box of the whole mask
        if seed_points is None:
            return None
        seed_points = seed_points.reshape(-1, 2)
        x, y, width, height = cv2.boundingRect(seed_points)
        rows, cols = contrast.shape
        close = 0 if kernels.close is None else kernels.close.shape[0] // 2
        reach = kernels.local.shape[0] // 2
        margin = ROI_MARGIN
        while True:
            # Even corners: the labelling's 2 x 2 blocks lie as on the whole image, and so
            # the labels come in the same order.
            x0, y0 = max(0, x - margin) & ~1, max(0, y - margin) & ~1
            x1, y1 = min(cols, x + width + margin), min(rows, y + height + margin)
            whole = x0 == 0 and y0 == 0 and x1 == cols and y1 == rows
            # The closing reaches 2 * close pixels, the local peak `reach` more.
            cx0, cy0, cx1, cy1 = max(0, x0 - 2 * close), max(0, y0 - 2 * close), min(cols, x1 + 2 * close), min(rows, y1 + 2 * close)
            px0, py0, px1, py1 = max(0, cx0 - reach), max(0, cy0 - reach), min(cols, cx1 + reach), min(rows, cy1 + reach)
            local_peak = cv2.dilate(tophat[py0:py1, px0:px1], kernels.local)[cy0 - py0 : cy1 - py0, cx0 - px0 : cx1 - px0]
            warm = cv2.compare(contrast[cy0:cy1, cx0:cx1], warm_level, cv2.CMP_GT)
            grow = cv2.bitwise_and(warm, _near_local_peak(tophat[cy0:cy1, cx0:cx1], local_peak, local_level), dst=warm)
            if kernels.close is not None:
                grow = cv2.morphologyEx(grow, cv2.MORPH_CLOSE, kernels.close)
            grow = grow[y0 - cy0 : y1 - cy0, x0 - cx0 : x1 - cx0]
            count, window = cv2.connectedComponentsWithAlgorithm(grow, 8, cv2.CV_32S, cv2.CCL_GRANA)
            candidate = np.zeros(count, dtype=bool)
            candidate[window.reshape(-1)[(seed_points[:, 1] - y0) * window.shape[1] + (seed_points[:, 0] - x0)]] = True  # flat: cheaper
            candidate[0] = False  # label 0 is the background
            if whole:
                break
            edges = [edge for edge, inside in ((window[0], y0 > 0), (window[-1], y1 < rows), (window[:, 0], x0 > 0), (window[:, -1], x1 < cols)) if inside]
            if not candidate[np.concatenate(edges)].any():
                break
            margin *= 4
        labels = self._work.zeros("labels", contrast.shape, np.int32, (slice(y0, y1), slice(x0, x1)))
        labels[y0:y1, x0:x1] = window
        points = cv2.findNonZero(grow)
        points = np.zeros((0, 2), dtype=np.int32) if points is None else points.reshape(-1, 2) + np.array([x0, y0], dtype=np.int32)
        return labels, candidate, points

    def _blobs(self, tophat, contrast, points, labels, candidate, origin, scale, extent, coarse=False, min_rows=0, crowd=False):
        """Box, area, body and peak smoothed contrast of each candidate blob. The box spans
        the blob's pixels whose contrast in the unsmoothed image reaches ``extent_level`` of
        the blob's peak: the smoothing and the low grow threshold would otherwise widen small
        blobs by a pixel or two each side. The area counts those pixels (and the legs below
        them); the body, which min_fill judges, on the halved images also the part's cooler
        pixels inside the box (elsewhere it is the area)."""
        xs, ys = points[:, 0], points[:, 1]
        # Image values at the pixels read through flat indices (the images are contiguous):
        # NumPy's indexing by rows and columns costs several times as much.
        width = labels.shape[1]
        lab = labels.reshape(-1)[ys * width + xs]
        sel = candidate[lab]
        if not sel.any():
            return None
        # Sorted by blob once (stable: raster order within a blob, so a blob's first and last
        # pixels are on its top and bottom rows); every step after keeps that order.
        order = np.argsort(lab[sel], kind="stable")
        xs, ys, lab = xs[sel][order], ys[sel][order], lab[sel][order]
        starts, ends = _runs(lab)
        if min_rows > 1:  # blobs of fewer rows are left out (the foot row still sees them)
            tall_enough = ys[ends - 1] - ys[starts] + 1 >= min_rows
            if not tall_enough.all():
                if not tall_enough.any():
                    return None
                keep = np.repeat(tall_enough, ends - starts)
                xs, ys, lab = xs[keep], ys[keep], lab[keep]
                ends = np.cumsum((ends - starts)[tall_enough])
                starts = np.concatenate(([0], ends[:-1]))
        pixel = ys * width + xs
        smoothed = contrast.reshape(-1)[pixel].astype(np.float32)
        raw = tophat.reshape(-1)[pixel].astype(np.float32)
        if self.params.core_level < 1:
            parts = self._split_side_by_side(xs, ys, lab, raw, starts, ends, crowd)
            if parts is not None:  # some blob was split: its parts' pixels go together, each in raster order
                order = np.argsort(parts, kind="stable")
                xs, ys, smoothed, raw = xs[order], ys[order], smoothed[order], raw[order]
                starts, ends = _runs(parts[order])
        # Per-blob reductions at once over each run (blob k is run k).
        peak = np.maximum.reduceat(smoothed, starts)
        raw_peak = np.maximum.reduceat(raw, starts)
        grown_bottom = ys[ends - 1]  # each blob's bottom row before the extent level (its cooler legs included)
        grown = (xs, ys, starts, ends)  # every part's pixels, its cooler ones included
        # Every candidate keeps at least its raw peak pixel, so there is still one run per candidate.
        strong = raw >= np.repeat(extent * raw_peak, ends - starts)
        ends = np.cumsum(np.add.reduceat(strong, starts, dtype=np.intp))
        starts = np.concatenate(([0], ends[:-1]))
        xs, ys = xs[strong], ys[strong]
        peak = peak.astype(np.float64)
        # Each blob's pixels per row, counted once for the stacked split and the head width.
        row_counts = _row_counts(ys, starts, ends, ys[starts], ys[ends - 1] - ys[starts] + 1)
        if self.params.split_ratio > 0 and not crowd:  # the crowd level puts fragments together, it does not cut
            starts, ends, peak, xs, ys, part = self._split_stacked(starts, ends, peak, xs, ys, origin, scale, grown_bottom, row_counts)
            if part is not None:  # blobs were cut: other runs, counted again
                row_counts = None
        else:
            part = None
        # Each blob's pixels are in raster order: its first is on its top row, its last on its bottom row.
        box = np.stack(
            [np.minimum.reduceat(xs, starts), ys[starts], np.maximum.reduceat(xs, starts), ys[ends - 1]], axis=1
        ).astype(np.float64)
        area = (ends - starts).astype(np.float64)
        # Down the legs: on the halved images (large people, far ones blurred to one
        # temperature) through the blob's rows; on the frame, where the blob's noise fringe
        # would lead the box on, through leg rows only (a small person's lower legs just under
        # the extent level otherwise leave the foot row to be found from a torso row).
        box[:, 3], legs = _down_the_legs(box, labels, labels[ys[starts], xs[starts]], None if coarse else tophat)
        area = area + legs
        # A large person's coat or trousers may be cooler than half the face, leaving bands
        # under the extent level across the body: on the halved images (large people only,
        # their noise averaged) the body that min_fill judges holds the part's cooler pixels
        # too (counted only where the pixels above the extent level fall short).
        body = area
        if coarse:
            short = np.flatnonzero(area < self.params.min_fill * (box[:, 2] - box[:, 0] + 1) * (box[:, 3] - box[:, 1] + 1))
            if len(short):
                body = area.copy()
                body[short] = _part_pixels_inside(box[short], short if part is None else part[short], grown)
        box += np.array([-0.5, -0.5, 0.5, 0.5])  # pixel centres are at integers: a box spans its pixels' edges
        return box, area, body, peak, _head_width(xs, ys, starts, ends, row_counts)

    def _split_side_by_side(self, xs, ys, lab, value, starts, ends, crowd=False):
        """Labels that split blobs holding several people side by side. The cores of a blob
        are its parts above ``core_level`` of its peak (unsmoothed contrast, which keeps the
        valleys between people) at least ``CORE_FRACTION`` of its largest core; cores sharing
        more than half their columns are one person's (a body and its legs) or people one
        behind the other (left to _split_stacked) and are grouped. Every blob pixel goes to
        the group of its nearest core. The split is kept only if every part is upright
        (height / width at least 1.2) and at least a quarter as tall as the blob. The pixels come
        sorted by blob (runs ``starts:ends``); None when no blob is split. The smaller cores
        lying in the columns of one group's cores go with that group (see _with_small_cores).

        ``crowd`` (the crowd level, see _crowd_search): a pixel goes to the group of the core
        nearest along paths inside the blob (people touching in a row, arms and legs reached
        through the body they belong to), and every split is kept: each part is judged as a
        person on its own by the shape filters."""
        new = None
        for i in self._several_cores(xs, ys, value, starts, ends):
            idx = slice(starts[i], ends[i])
            px, py, val = xs[idx], ys[idx], value[idx]
            x0, y0 = int(px.min()), int(py.min())
            shape = (int(py.max()) - y0 + 1, int(px.max()) - x0 + 1)
            cores = np.zeros(shape, dtype=np.uint8)
            strong = val >= self.params.core_level * val.max()
            box_pixel = (py - y0) * shape[1] + (px - x0)  # flat indices in the blob's box (cheaper than rows and columns)
            cores.reshape(-1)[box_pixel[strong]] = 1
            n, core_labels, stats, _ = cv2.connectedComponentsWithStats(cores, connectivity=8)
            area = stats[1:, cv2.CC_STAT_AREA]
            big = np.flatnonzero(area >= max(2, CORE_FRACTION * area.max())) + 1
            if len(big) < 2 or len(big) >= MAX_PARTS:
                continue
            group = _column_groups(stats[big, cv2.CC_STAT_LEFT], stats[big, cv2.CC_STAT_WIDTH])
            if group.max() == 0:
                continue
            if crowd:
                nearest = _nearest_group(n, core_labels, stats, big, group)
                if new is None:
                    new = lab.astype(np.int64) * MAX_PARTS
                new[idx] += _geodesic_parts(px - x0, py - y0, core_labels, big, group, nearest)
                continue
            seeds, seed_group = _with_small_cores(stats, big, group)
            part = _nearest_group(n, core_labels, stats, seeds, seed_group).reshape(-1)[box_pixel]
            if part.min() >= 1 and self._upright_parts(px, py, part, shape[0]):
                if new is None:
                    new = lab.astype(np.int64) * MAX_PARTS
                new[idx] += part
        return new

    def _several_cores(self, xs, ys, value, starts, ends) -> np.ndarray:
        """The blobs (pixel runs ``starts:ends`` of pixels sorted by blob) of at least
        MIN_SPLIT_AREA pixels with 2 to MAX_PARTS - 1 cores of at least CORE_FRACTION of their
        largest: the only ones _split_side_by_side may split, found for all blobs at once (one
        labelling of every blob's cores; the blobs do not touch, so neither do their cores)."""
        run = np.repeat(np.arange(len(starts)), ends - starts)
        strong = value >= self.params.core_level * np.maximum.reduceat(value, starts)[run]
        x0, y0 = int(xs.min()), int(ys.min())
        width = int(xs.max()) - x0 + 1
        cores = np.zeros((int(ys.max()) - y0 + 1, width), dtype=np.uint8)
        strong_pixel = (ys[strong] - y0) * width + (xs[strong] - x0)  # flat indices: cheaper than rows and columns
        cores.reshape(-1)[strong_pixel] = 1
        count, core_labels = cv2.connectedComponentsWithAlgorithm(cores, 8, cv2.CV_32S, cv2.CCL_GRANA)
        core = core_labels.reshape(-1)[strong_pixel]
        blob_of_core = np.zeros(count, dtype=np.int64)
        blob_of_core[core] = run[strong]
        area, blob_of_core = np.bincount(core, minlength=count)[1:], blob_of_core[1:]
        largest = np.zeros(len(starts), dtype=np.int64)
        np.maximum.at(largest, blob_of_core, area)
        big = area >= np.maximum(2, CORE_FRACTION * largest[blob_of_core])
        count = np.bincount(blob_of_core[big], minlength=len(starts))
        return np.flatnonzero((ends - starts >= MIN_SPLIT_AREA) & (count >= 2) & (count < MAX_PARTS))

    @staticmethod
    def _upright_parts(px, py, part, blob_height) -> bool:
        for k in range(1, int(part.max()) + 1):  # the parts 1, 2, ...
            inside = part == k
            if not inside.any():  # a group whose cores all share another's nearest label
                continue
            h = int(py[inside].max() - py[inside].min()) + 1
            w = int(px[inside].max() - px[inside].min()) + 1
            if h < 1.2 * w or 4 * h < blob_height:
                return False
        return True

    def _split_stacked(self, starts, ends, peak, xs, ys, origin, scale, grown_bottom, row_counts):
        """Split blobs that are people standing one behind the other (the far one's feet
        touching the near one's head in the image) at the narrowest row between them: a row
        at most ``split_ratio`` as wide as the widest rows above and below it, with at least
        a third of the blob on each side (a single person's neck leaves only the head above).
        With calibration, a blob without such a row but ``stack_ratio`` times taller than a
        person at its bottom row is cut where the person standing there ends; and a narrow row
        is not cut at when what lies below it, down to the blob's ``grown_bottom`` row (its
        pixels under the extent level included), is less than 1 / ``stack_ratio`` of a person
        standing there: that is one person's cooler, narrower legs, not a nearer person.
        ``row_counts``: each blob's pixels per row (_row_counts). Also returns the blob (run)
        each new run was cut from (None: every run its own)."""
        top = ys[starts]  # pixels in raster order
        heights = ys[ends - 1] - top + 1
        tall = heights >= 2 * max(self.params.min_height_px, 4)
        if self._person_height(origin, scale) is None:  # only a narrow row can split a blob
            tall &= _narrowest_row(row_counts, heights) <= self.params.split_ratio
        tall = np.flatnonzero(tall)
        if len(tall) == 0:
            return starts, ends, peak, xs, ys, None
        runs = [(int(a), int(b)) for a, b in zip(starts, ends)]
        pieces: list[tuple[np.ndarray, np.ndarray, int]] = []
        untouched = np.ones(len(starts), dtype=bool)
        for i in tall:
            a, b = runs[i]
            parts = _split_rows(
                xs[a:b], ys[a:b], self.params.split_ratio, 2, self._person_height(origin, scale), self.params.stack_ratio,
                int(grown_bottom[i]),
            )
            if len(parts) > 1:
                untouched[i] = False
                pieces += [(px, py, i) for px, py in parts]
        if not pieces:
            return starts, ends, peak, xs, ys, None
        keep_x = [xs[a:b] for (a, b), u in zip(runs, untouched) if u] + [px for px, _, _ in pieces]
        keep_y = [ys[a:b] for (a, b), u in zip(runs, untouched) if u] + [py for _, py, _ in pieces]
        lengths = np.array([len(x) for x in keep_x])
        new_ends = np.cumsum(lengths)
        source = np.r_[np.flatnonzero(untouched), [i for _, _, i in pieces]].astype(np.intp)
        return new_ends - lengths, new_ends, peak[source], np.concatenate(keep_x), np.concatenate(keep_y), source

    def _person_height(self, origin, scale):
        """Expected person height, pixels of the image being searched, for a blob whose
        bottom pixel row is ``y`` in it; None without calibration."""
        if self.profile is None:
            return None
        p = self.params

        def height(y: int) -> float:
            v = origin[1] + (y + 1.0) / scale - 0.5  # the bottom edge of that row, frame pixels
            return float(self.profile.height_px(v - self._pitch_px, p.person_height_m)) * scale

        return height

    def _select(self, box, area, body, peak_sigma, head, origin, scale, feet: FootContext, band, coarse=False) -> Detections:
        """Shape filters (heights within ``band``, pixels of the image searched; ``body`` for
        min_fill, ``area`` for the rest, see _blobs), the foot row
        to a fraction of a pixel, calibration bound and score; boxes mapped to frame pixels."""
        p = self.params
        w = box[:, 2] - box[:, 0]  # boxes span whole pixels: w, h >= 1
        h = box[:, 3] - box[:, 1]
        aspect = h / w
        fill = area / (w * h)
        keep = (h >= band[0]) & (h <= band[1]) & (area >= p.min_area_px)
        keep &= (aspect >= p.min_aspect) & (aspect <= p.max_aspect) & (body / (w * h) >= p.min_fill)
        # Shape needs resolution in the scene: frame pixels (an enlarged crop adds none); a
        # halved image holds large people only.
        large = h >= COARSE_SMALLEST_PX if coarse else h / max(scale, 1.0) >= p.shape_min_px
        keep &= ~large | (
            (aspect >= p.large_min_aspect) & (aspect <= p.large_max_aspect) & (head <= p.max_head_width) & (fill <= p.max_fill)
        )
        box = box[keep]
        box[:, 3] = refine_bottoms(feet, box)
        xyxy = to_frame(box, origin, scale)
        aspect, fill, peak_sigma = aspect[keep], fill[keep], peak_sigma[keep]
        s_contrast = peak_sigma / (peak_sigma + p.threshold_sigma)
        shape_terms = [
            np.exp(-0.5 * (np.log(aspect / TYPICAL_ASPECT) / ASPECT_SPREAD) ** 2),
            np.minimum(1.0, fill / 0.5),
        ]
        ok = np.ones(len(xyxy), dtype=bool)
        if self.profile is not None:
            expected = self.profile.height_px(xyxy[:, 3] - self._pitch_px, p.person_height_m)
            ratio = np.maximum(xyxy[:, 3] - xyxy[:, 1], 1e-9) / np.maximum(expected, 1e-9)
            ok = (ratio >= p.height_range[0]) & (ratio <= p.height_range[1])
            shape_terms.append(np.exp(-0.5 * (np.log(ratio) / HEIGHT_SPREAD) ** 2))
        # The terms multiplied in turn, as np.prod would, without stacking them into an array first.
        s_shape = functools.reduce(np.multiply, shape_terms) ** (1.0 / len(shape_terms))
        score = np.sqrt(s_contrast * s_shape)
        ok &= score >= p.min_score
        return Detections(xyxy[ok], score[ok], np.full(int(ok.sum()), p.label, dtype=object))

    def _tophat(self, grey: np.ndarray, kernels: "_Kernels", crowd: bool = False) -> np.ndarray:
        """Contrast above the background. The background is the larger of two grey openings,
        by a horizontal line wider than a person and by a vertical line taller than one:
        what is left once every bright thing that fits neither line is removed. Long
        structures (a ballast bed, a horizon, ground texture streaks) stay in the background;
        a person does not. The image is extended by replication first so that the border
        rows and columns get a fair background too.

        ``crowd`` (the crowd level): the vertical opening alone, what is above and below a
        warm region: a row of people touching each other fits the horizontal line and would
        be taken for background."""
        work = self._work
        tall = _line_opening(grey, kernels.tall.shape[0], 0, work, "tall")
        if crowd:
            return cv2.subtract(grey, tall, dst=work.array("tophat", grey.shape, grey.dtype))
        wide = _line_opening(grey, kernels.wide.shape[1], 1, work, "wide")
        background = cv2.max(wide, tall, dst=wide)  # wide is scratch
        return cv2.subtract(grey, background, dst=work.array("tophat", grey.shape, grey.dtype))

    def _smoothed(self, tophat: np.ndarray, k: int) -> tuple[np.ndarray, float]:
        """The contrast box-filtered over k x k pixels, and how many of its grey levels one
        input grey level is."""
        if k == 1:
            return tophat, 1.0
        if tophat.dtype == np.uint8 and k * k * 255 <= 65535:
            # Sum (not mean) over the window, in 16 bits: exact and fast.
            sums = self._work.array("contrast", tophat.shape, np.uint16)
            return cv2.boxFilter(tophat, cv2.CV_16U, (k, k), dst=sums, normalize=False), float(k * k)
        return cv2.boxFilter(tophat, -1, (k, k), dst=self._work.array("contrast", tophat.shape, tophat.dtype)), 1.0

    def _noise(self, contrast: np.ndarray, unit: float) -> tuple[float, float]:
        """Robust noise sigma and offset of the contrast image: its median, and the distance
        from the 15.87th percentile to the median (one sigma for normal noise; the lower half
        is untouched by warm objects)."""
        sample = _sample(contrast, NOISE_SAMPLE)
        n = sample.size
        low, offset = _order_statistics(sample, (int(n * 0.1587), n // 2))
        return max(offset - low, self.params.min_noise * unit), offset


@dataclass(frozen=True)
class _Kernels:
    smooth: int
    wide: np.ndarray
    tall: np.ndarray
    local: np.ndarray
    close: np.ndarray | None


def _odd(n: float) -> int:
    n = max(1, int(round(n)))
    return n if n % 2 else n + 1


def _runs(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) of each run of equal ``values`` (sorted, not empty)."""
    change = np.flatnonzero(values[1:] != values[:-1]) + 1
    return np.concatenate(([0], change)), np.concatenate((change, [len(values)]))


def _head_width(xs: np.ndarray, ys: np.ndarray, starts: np.ndarray, ends: np.ndarray, counts: np.ndarray | None = None) -> np.ndarray:
    """Per blob (pixel runs ``starts:ends``, each in raster order), the median pixels per row of
    its top sixth over the width of its widest quarter of rows (the least of them): about a
    third for a person's head, 1 for a rectangle. Medians, not the mean and the widest row: a
    person's shoulders and arms span about a third of the height, and a blob's first row
    (its noise fringe) or one row a pixel wider is no part of its shape; on a narrow blob
    one such row moved the measure by a fifth (a lit window's top sixth 0.81 of its widest
    row, 0.92 of its widest quarter). ``counts``: _row_counts of the blobs, when known."""
    top = ys[starts]  # pixels in raster order
    height = ys[ends - 1] - top + 1
    if counts is None:
        counts = _row_counts(ys, starts, ends, top, height)
    tall = counts.shape[1]
    rows = np.arange(tall)[None, :]
    head_rows = np.maximum(1, np.round(height / 6.0)).astype(np.intp)
    # The rows past a blob's bottom sort first (-1) and its head rows' others last (tall + 1).
    head = np.sort(np.where(rows < head_rows[:, None], counts, tall + 1), axis=1)
    body = np.sort(np.where(rows < height[:, None], counts, -1), axis=1)
    picks = np.arange(len(starts))
    head_median = 0.5 * (head[picks, (head_rows - 1) // 2] + head[picks, head_rows // 2])
    widest_quarter = body[picks, tall - np.maximum(1, height // 4)]
    return head_median / np.maximum(widest_quarter, 1)


def _part_pixels_inside(box: np.ndarray, part: np.ndarray, grown) -> np.ndarray:
    """Per box (first and last pixel columns and rows), the pixels inside it of the blob or
    blob part ``part`` it was measured on: ``grown`` holds their pixels (x, y, and the runs
    ``starts:ends`` of each), all at once (each box paired with its part's pixels)."""
    xs, ys, starts, ends = grown
    lengths = (ends - starts)[part]
    box_of = np.repeat(np.arange(len(box)), lengths)
    first = np.cumsum(lengths) - lengths
    pixel = np.arange(int(lengths.sum())) + np.repeat(starts[part] - first, lengths)
    x, y, b = xs[pixel], ys[pixel], box[box_of]
    inside = (x >= b[:, 0]) & (x <= b[:, 2]) & (y >= b[:, 1]) & (y <= b[:, 3])
    return np.bincount(box_of, weights=inside, minlength=len(box))


def _down_the_legs(box: np.ndarray, labels: np.ndarray, component: np.ndarray, contrast=None) -> tuple[np.ndarray, np.ndarray]:
    """The bottom pixel row of each box taken down through the rows below it that hold pixels
    of the same blob within the box's columns (down to a part cut from the same blob below
    it), and how many such pixels that adds: a near
    person's legs and feet are often much cooler than the face and fall below the extent
    level, but they are where the distance is measured. With ``contrast`` (the unsmoothed
    contrast image), each such row must also sum to at least LEG_ROW_LEVEL of the box's bottom
    row over the box's columns: a leg row, not a noise pixel of the blob's fringe."""
    bottom = box[:, 3].copy()
    added = np.zeros(len(box))
    pixels = box.astype(int)
    for i in _leg_row_below(pixels, labels, component, contrast):
        x1, y1, x2, y2 = pixels[i]
        depth = y2 - y1 + 1  # the legs are about as long as the rest of a person
        below = (component == component[i]) & (box[:, 1] > y2)  # a nearer person cut from the same blob
        if below.any():
            depth = min(depth, int(box[below, 1].min()) - y2 - 1)
        strip = labels[y2 + 1 : y2 + 1 + depth, x1 : x2 + 1] == component[i]
        rows = strip.any(axis=1)
        if contrast is not None:
            sums = contrast[y2 : y2 + 1 + depth, x1 : x2 + 1].sum(axis=1, dtype=np.float64)
            rows &= sums[1 : 1 + len(rows)] >= LEG_ROW_LEVEL * sums[0]
        n = len(rows) if rows.all() else int(np.argmin(rows))
        bottom[i] = y2 + n
        added[i] = strip[:n].sum()
    return bottom, added


def _leg_row_below(pixels: np.ndarray, labels: np.ndarray, component: np.ndarray, contrast) -> np.ndarray:
    """The boxes (first and last pixel columns and rows) that _down_the_legs may take down
    one row at least, for all at once: those with a pixel of their blob in the row just below,
    within their columns (and, with ``contrast``, that row a leg row). Most are not, and are
    then left out of its loop."""
    x1, y2 = pixels[:, 0], pixels[:, 3]
    inside = y2 + 1 < labels.shape[0]
    k = np.arange(int((pixels[:, 2] - x1).max()) + 1 if len(pixels) else 0)
    cols = np.minimum(x1[:, None] + k, labels.shape[1] - 1)
    in_box = k[None, :] <= (pixels[:, 2] - x1)[:, None]
    row = np.minimum(y2 + 1, labels.shape[0] - 1)[:, None]
    candidate = inside & ((labels[row, cols] == component[:, None]) & in_box).any(axis=1)
    if contrast is not None:
        # The box's bottom row and the row below gathered at once (fewer calls on these few pixels).
        sums = (contrast[np.stack((y2[:, None], row)), cols].astype(np.float64) * in_box).sum(axis=2)
        candidate &= sums[1] >= LEG_ROW_LEVEL * sums[0]
    return np.flatnonzero(candidate)


def _column_groups(left: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Group index (0, 1, ...) of each core; cores whose column spans overlap by more than
    half of the narrower one share a group (transitively)."""
    n = len(left)
    group = np.arange(n)
    right = left + width
    overlap = np.minimum(right[:, None], right[None, :]) - np.maximum(left[:, None], left[None, :])
    joined = overlap > 0.5 * np.minimum(width[:, None], width[None, :])
    for _ in range(n):  # propagate the smallest index through joined pairs
        merged = np.where(joined, group[None, :], n).min(axis=1)
        if (merged == group).all():
            break
        group = np.minimum(group, merged)
    present = np.zeros(n, dtype=bool)
    present[group] = True
    return (np.cumsum(present) - 1)[group]  # 0, 1, ... in the order of the smallest indices


def _with_small_cores(stats: np.ndarray, big: np.ndarray, group: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cores (labels) that anchor the split and their groups: the ``big`` ones (groups
    ``group``) and each smaller core sharing more than half its columns with big cores of one
    group only. Too small to be a person of their own (a head, an arm), such cores are still
    part of the person in whose columns they lie: a torso with cores only at its hands would
    otherwise hand its head to a neighbour whose core is nearer in a straight line."""
    is_small = np.ones(len(stats), dtype=bool)
    is_small[0] = False  # the background
    is_small[big] = False
    small = np.flatnonzero(is_small)
    if len(small) == 0:
        return big, group
    left, width = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_WIDTH]
    right = left + width
    overlap = np.minimum(right[small, None], right[None, big]) - np.maximum(left[small, None], left[None, big])
    shares = overlap > 0.5 * np.minimum(width[small, None], width[None, big])  # small x big
    groups = np.where(shares, group[None, :], -1)
    first = groups.max(axis=1)
    sole = (first >= 0) & (np.where(shares, group[None, :], first[:, None]) == first[:, None]).all(axis=1)
    return np.r_[big, small[sole]], np.r_[group, first[sole]]


def _nearest_group(n: int, core_labels: np.ndarray, stats: np.ndarray, big: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Per pixel of a blob's box, the group (1, 2, ...) of the nearest of the cores ``big``
    (labels of ``core_labels``, ``n`` of them with the background; their groups ``group``)."""
    not_big = np.full(n, 255, dtype=np.uint8)
    not_big[big] = 0
    _, nearest = cv2.distanceTransformWithLabels(not_big[core_labels], cv2.DIST_L2, 3, labelType=cv2.DIST_LABEL_CCOMP)
    # nearest numbers the cores its own way: map each of its labels, read at the core's
    # first pixel (raster order: on its top row, the leftmost there), to a group
    top = stats[big, cv2.CC_STAT_TOP]
    first = np.argmax(core_labels[top] == big[:, None], axis=1)
    to_group = np.zeros(int(nearest.max()) + 1, dtype=np.int64)
    to_group[nearest[top, first]] = group + 1
    return to_group[nearest]


def _geodesic_parts(cols: np.ndarray, rows: np.ndarray, core_labels, big, group, nearest) -> np.ndarray:
    """Per pixel of a blob (``cols``, ``rows`` in the box of ``core_labels``), the group
    (1, 2, ...) of the core (``big``, their groups ``group``) nearest to it along paths inside
    the blob: the cores' groups grown a pixel at a time over the blob, a pixel reached by two
    at once going to its ``nearest`` group in a straight line where that is one of them. A
    limb hanging from a body goes with that body even when another person's core is nearer
    in a straight line."""
    to_group = np.zeros(int(core_labels.max()) + 1, dtype=np.uint8)
    to_group[big] = group + 1
    parts = to_group[core_labels]
    inside = np.zeros(parts.shape, dtype=bool)
    inside[rows, cols] = True
    nearest = nearest.astype(np.uint8)
    kernel = np.ones((3, 3), dtype=np.uint8)
    for _ in range(parts.size):
        highest = cv2.dilate(parts, kernel)
        lowest = 255 - cv2.dilate(np.where(parts > 0, 255 - parts, 0).astype(np.uint8), kernel)  # 255 where no group is near
        reached = inside & (parts == 0) & (highest > 0)
        if not reached.any():
            break
        tie = (highest != lowest) & ((nearest == highest) | (nearest == lowest))
        parts = np.where(reached, np.where(tie, nearest, highest), parts).astype(np.uint8)
    return parts[rows, cols].astype(np.int64)


def _narrowest_row(row_counts: np.ndarray, heights: np.ndarray) -> np.ndarray:
    """Per blob (its pixels in each row from the top, ``row_counts``; ``heights`` rows), the least
    width of a row that _split_rows may cut at, relative to the widest rows above and below
    it (inf where none): what its first cut is decided on, for all blobs at once."""
    return _cut_ratios(row_counts.astype(np.float64), heights).min(axis=1)


def _row_counts(ys: np.ndarray, starts: np.ndarray, ends: np.ndarray, top: np.ndarray, heights: np.ndarray) -> np.ndarray:
    """Per blob (pixel runs ``starts:ends``, top row ``top``, ``heights`` rows), its pixels
    in each row from the top, zero past its bottom: blobs x the tallest blob's rows."""
    run = np.repeat(np.arange(len(starts)), ends - starts)
    tall = int(heights.max())
    return np.bincount(run * tall + (ys - top[run]), minlength=len(starts) * tall).reshape(len(starts), tall)


def _cut_ratios(widths: np.ndarray, heights: np.ndarray) -> np.ndarray:
    """Per blob (a row of ``widths``: pixels in each of its rows from the top, zero past its
    ``heights`` rows), each row's width relative to the widest rows above and below it where
    _split_rows may cut (at least a third of the blob on each side, not the top row), inf
    elsewhere."""
    above = np.maximum.accumulate(widths, axis=1)  # widest row at or above each row
    below = np.maximum.accumulate(widths[:, ::-1], axis=1)[:, ::-1]  # at or below (rows past a blob's bottom are empty)
    rows = np.arange(widths.shape[1])[None, :]
    h = np.asarray(heights)[:, None]
    ok = (rows >= h / 3) & (rows <= h - h / 3)  # (not the top row: rel[:, 0] stays inf)
    rel = np.full(widths.shape, np.inf)
    narrower = np.minimum(above[:, :-1], below[:, 1:])  # 0 only past a blob's bottom (not ok anyway): left inf
    np.divide(widths[:, 1:], narrower, out=rel[:, 1:], where=narrower > 0)
    rel[~ok] = np.inf
    return rel


def _split_rows(
    xs: np.ndarray, ys: np.ndarray, ratio: float, depth: int, person_height=None, too_tall: float = 1.35, grown_bottom: int = -1
):
    """The pixels of one blob, split at its narrowest qualifying row or, failing that, where a
    person standing at its bottom row ends (see _split_stacked). ``grown_bottom``: the row the
    blob's cooler pixels reach down to (default: its bottom row)."""
    y0 = int(ys.min())
    widths = np.bincount(ys - y0).astype(np.float64)
    h = len(widths)
    if depth <= 0 or h < 8:
        return [(xs, ys)]
    grown_bottom = max(grown_bottom, y0 + h - 1)
    rel = _cut_ratios(widths[None, :], (h,))[0]
    rows = np.arange(h)
    if person_height is not None:
        # A row with less than 1 / too_tall of a person standing at the blob's bottom below
        # it is a person's waist above cooler, narrower legs, not a nearer person's neck.
        expected = person_height(grown_bottom)
        if expected > 0:
            rel[too_tall * (grown_bottom - (y0 + rows) + 1) < expected] = np.inf
    else:
        # Without calibration, perspective: with the camera at least as high as people's heads,
        # a person lower in the image stands nearer and is at least as tall, so a row with
        # less below it (cooler pixels included) than above is no nearer person's neck but a
        # cooler band of the one person (a coat between a warm face and warm hands).
        rel[grown_bottom - (y0 + rows) + 1 < rows] = np.inf
    r = int(np.argmin(rel))
    if rel[r] > ratio:
        if person_height is None:
            return [(xs, ys)]
        expected = person_height(y0 + h - 1)
        if not (expected > 0 and h > too_tall * expected):
            return [(xs, ys)]
        r = h - int(round(expected))
        near = ys >= y0 + r
        if r < 2 or not near.any() or expected < UPRIGHT * (int(xs[near].max()) - int(xs[near].min()) + 1):
            return [(xs, ys)]  # what would be the near person is not upright: not two people
    upper = ys < y0 + r  # the narrow row (the near person's neck) goes with the near person
    return _split_rows(xs[upper], ys[upper], ratio, depth - 1, person_height, too_tall) + _split_rows(
        xs[~upper], ys[~upper], ratio, depth - 1, person_height, too_tall, grown_bottom
    )


def _robust_range(grey: np.ndarray) -> float:
    """1st to 99th percentile of the grey levels (sampled), the scene's dynamic range."""
    sample = _sample(grey, RANGE_SAMPLE)
    n = sample.size
    low, high = _order_statistics(sample, (n // 100, n - 1 - n // 100))
    return high - low


def _sample(image: np.ndarray, least: int) -> np.ndarray:
    """Every n-th row and column of ``image``, n the largest step that leaves ``least`` pixels."""
    step = max(1, int(np.sqrt(image.shape[0] * image.shape[1] / least)))
    return image[::step, ::step]


def _order_statistics(sample: np.ndarray, ranks: tuple[int, ...]) -> list[float]:
    """The values of the given ranks (0 = smallest) in ``sample``: for 8- and 16-bit images
    from a histogram (one pass, no sort), else by partition."""
    if sample.dtype in (np.uint8, np.uint16):
        counts = np.cumsum(np.bincount(sample.ravel()))
        return [float(v) for v in np.searchsorted(counts, np.asarray(ranks) + 1)]  # the first value with more below
    part = np.partition(sample.ravel(), ranks)
    return [float(part[r]) for r in ranks]


def _line_opening(grey: np.ndarray, length: int, axis: int, work: Workspace, name: str) -> np.ndarray:
    """Grey opening of ``grey`` by a line of odd ``length`` along ``axis`` (0: vertical), the
    image extended by replication: what cv2.morphologyEx(MORPH_OPEN) gives on the replicated
    image, the same values, in a third less time for lines of 31-81 px (logarithmic
    decomposition: the min over 2s rows is the min of two shifted mins over s, so a line of L
    costs about log2(L) passes of cv2.min instead of L / 2). The result is a view into
    ``work``'s buffers of ``name``, valid until the next call."""
    key = (name, grey.shape, grey.dtype.str, length, axis)
    return work.cached(key, lambda: _LineOpening(grey.shape, grey.dtype, length, axis))(grey)


class _LineOpening:
    """_line_opening for one image size, type, length and axis: its buffers and the views
    every pass of cv2.min / cv2.max reads and writes, made once (per frame only the OpenCV
    calls are left: numpy slicing costs about as much as a pass on a small image)."""

    def __init__(self, shape: tuple[int, int], dtype, length: int, axis: int):
        r = length // 2
        rows, cols = shape
        padded_shape = (rows + 4 * r, cols) if axis == 0 else (rows, cols + 4 * r)
        self._padded = np.empty(padded_shape, dtype)
        # Beyond the replicated border the erosion has nothing to take (morphologyEx's
        # default): the outer r rows or columns hold the type's top value, written once;
        # every frame writes the image and its replicated border inside them.
        top = np.inf if np.dtype(dtype) == np.float32 else np.iinfo(dtype).max
        if r > 0:
            outer = (self._padded[:r], self._padded[-r:]) if axis == 0 else (self._padded[:, :r], self._padded[:, -r:])
            for part in outer:
                part[...] = top
            self._inner = self._padded[r:-r] if axis == 0 else self._padded[:, r:-r]
        else:
            self._inner = self._padded
        self._pads = (r, r, 0, 0) if axis == 0 else (0, 0, r, r)
        buffers = (np.empty(padded_shape, dtype), np.empty(padded_shape, dtype))

        def part(a: np.ndarray, start: int, stop: int) -> np.ndarray:
            return a[start:stop] if axis == 0 else a[:, start:stop]

        # Erosion then dilation, each by windows of span + step from two of span, overlapping:
        # a pass leaves step fewer rows (columns), ping-ponging between the two buffers.
        self._passes = []
        current, k = self._padded, 0
        for op in (cv2.min, cv2.max):
            span = 1
            while span < length:
                step = min(span, length - span)
                m = current.shape[axis] - step
                out = part(buffers[k], 0, m)
                self._passes.append((op, part(current, 0, m), part(current, step, m + step), out))
                current, k, span = out, k ^ 1, span + step
        self._result = current

    def __call__(self, grey: np.ndarray) -> np.ndarray:
        cv2.copyMakeBorder(grey, *self._pads, cv2.BORDER_REPLICATE, dst=self._inner)
        for op, a, b, out in self._passes:
            op(a, b, dst=out)
        return self._result


def _near_local_peak(tophat: np.ndarray, local_peak: np.ndarray, level: float) -> np.ndarray:
    """Mask of ``tophat >= level * local_peak`` (the product in float32). On integer images
    through a table of the least passing contrast for each local peak value: a look-up and an
    integer compare instead of two float conversions of the image (a tenth of the cost)."""
    if tophat.dtype == np.float32:
        return cv2.compare(tophat, local_peak * np.float32(level), cv2.CMP_GE)
    least = _least_passing(np.dtype(tophat.dtype).str, float(level))
    threshold = cv2.LUT(local_peak, least) if tophat.dtype == np.uint8 else least[local_peak]
    return cv2.compare(tophat, threshold, cv2.CMP_GE)


@functools.lru_cache(maxsize=8)
def _least_passing(dtype: str, level: float) -> np.ndarray:
    """Per value v of an integer type, the least integer t with t >= float32(v) * float32(level)."""
    values = np.arange(np.iinfo(dtype).max + 1, dtype=np.float32)
    return np.ceil(values * np.float32(level)).astype(dtype)  # level < 1: never above v itself


def _below(threshold: float, image: np.ndarray) -> float:
    """The value v such that ``image > v`` means ``image > threshold`` (integers compare to
    the floor of a fractional threshold)."""
    return float(np.floor(threshold)) if image.dtype != np.float32 else threshold
