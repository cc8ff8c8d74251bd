"""Multi-scale search: the frame and its halvings, one detection per person across them.

The background lines of the top-hat (``background_width_px`` x ``background_height_px``) must
exceed a person, or the person is taken for background and only its edges and hottest parts
are left: fragments. Rather than lines long enough for the nearest person (which would keep
large clutter such as a lit window and cost more for every frame), the search runs on the frame
and on its halvings with the same lines in pixels of each: level k finds people up to
``2**k`` times taller. Each level takes the people it sees whole, from a third of its largest
(an overlap with the finer level) up to ``LEVEL_FILL`` of the vertical line.

Across levels, a finer level's detection mostly inside a coarser one is either the same person
(the boxes overlap well: the finer one is kept, its foot row is the more precise) or a fragment
of it, a head or a torso (dropped).
"""

from __future__ import annotations

import cv2
import numpy as np

from fuzzyh_batch.types import Detections

LEVEL_FILL = 0.9  # a level finds people up to this fraction of the vertical background line
COARSE_SMALLEST_PX = 12.0  # a halved image takes people from this tall (its pixels): where the finer one may see fragments
INSIDE = 0.6  # a finer box with this fraction of its area inside a coarser one belongs to it
FULL_HEIGHT = 0.7  # ... and is a person (not a head or a torso) when at least this fraction as tall
COVERED = 0.5  # ... or when several finer ones together cover this fraction of it (people one behind the other)
SPAN = 0.85  # ... and reach from top to bottom over this fraction of its height


def level_count(max_height_px: float, largest_px: float, image_height: int, smallest_px: float) -> int:
    """How many levels (the frame is level 0) find people up to ``max_height_px`` frame pixels
    tall, a level finding them up to ``largest_px`` of its own pixels; no level so coarse that
    its image is shorter than two of its smallest people."""
    count = 1
    while largest_px * 2 ** (count - 1) < max_height_px and image_height / 2**count >= 2 * smallest_px:
        count += 1
    return count


def halve(image: np.ndarray) -> np.ndarray:
    """The image at half the size, each pixel the mean of 2 x 2 (an odd last row or column
    dropped, so that level pixel j spans frame pixels 2j and 2j + 1 exactly)."""
    h, w = image.shape[:2]
    even = image[: h - h % 2, : w - w % 2]
    return cv2.resize(even, (w // 2, h // 2), interpolation=cv2.INTER_AREA)


def merge_levels(per_level: list[Detections]) -> Detections:
    """One set from the detections of each level (finest first), coarse to fine. The finer
    detections lying mostly inside a coarser one replace it when they are people: one nearly
    as tall (the same person seen sharper, or one of several side by side that the coarser
    level saw as one), or several that together cover most of it from its top to its bottom
    (people one behind the other). Otherwise they are its fragments (a head, a torso) and are
    dropped."""
    kept = per_level[-1]
    for finer in reversed(per_level[:-1]):
        if len(kept) == 0 or len(finer) == 0:
            kept = Detections.concatenate([kept, finer])
            continue
        inside = _inside_fraction(finer.xyxy, kept.xyxy)  # finer x kept
        owner = np.argmax(inside, axis=1)
        belongs = inside[np.arange(len(finer)), owner] >= INSIDE
        fine_h = finer.xyxy[:, 3] - finer.xyxy[:, 1]
        fine_area = fine_h * (finer.xyxy[:, 2] - finer.xyxy[:, 0])
        coarse_h = kept.xyxy[:, 3] - kept.xyxy[:, 1]
        coarse_area = coarse_h * (kept.xyxy[:, 2] - kept.xyxy[:, 0])
        tall = belongs & (fine_h >= FULL_HEIGHT * coarse_h[owner])
        parts = np.bincount(owner[belongs], minlength=len(kept))
        covered = np.bincount(owner[belongs], weights=fine_area[belongs], minlength=len(kept)) / np.maximum(coarse_area, 1e-9)
        top = np.full(len(kept), np.inf)
        np.minimum.at(top, owner[belongs], finer.xyxy[belongs, 1])
        bottom = np.full(len(kept), -np.inf)
        np.maximum.at(bottom, owner[belongs], finer.xyxy[belongs, 3])
        # Several people one behind the other reach from the coarse box's top to its bottom
        # (the near one's feet); a head and a torso stop short of the (cooler) legs.
        stacked = (parts >= 2) & (covered >= COVERED) & (bottom - top >= SPAN * coarse_h)
        replaced = (np.bincount(owner[tall], minlength=len(kept)) > 0) | stacked
        take = ~belongs | tall | (belongs & stacked[owner])
        kept = Detections.concatenate([kept[np.flatnonzero(~replaced)], finer[np.flatnonzero(take)]])
    return kept


def _inside_fraction(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Fraction of the area of each box of ``a`` inside each box of ``b`` (len(a) x len(b))."""
    iw = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    area = np.maximum((a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]), 1e-9)
    return iw * ih / area[:, None]
