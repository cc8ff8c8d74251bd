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

A row of people touching each other fits the horizontal background line on every level, so
the levels see only their heads and limbs; the detector's crowd level looks at a halved
image again without that line, and ``assemble_fragments`` puts its people in where the levels
found only fragments of them.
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
FRAGMENT = 0.5  # a detection less than this fraction as tall as a crowd-level person, inside it or beside it with its head lower, is a part of someone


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
        replaced, take, _, _ = _finer_in_coarser(finer, kept)
        kept = Detections.concatenate([kept[np.flatnonzero(~replaced)], finer[np.flatnonzero(take)]])
    return kept


def assemble_fragments(found: Detections, crowd: Detections) -> Detections:
    """The crowd level's people (``crowd``) added to what the levels ``found``, where the
    levels saw no more of them than fragments: each found detection mostly inside one (as in
    merge_levels) less than FRAGMENT as tall, and not several one behind the other. Those
    fragments are dropped, and so is a found detection beside such a person that is less
    than FRAGMENT as tall with its top below the middle of the person: with the camera at
    least as high as people's heads (a train's), someone whose head is lower in the image
    stands nearer and is taller, so a short warm thing there is a part of someone (legs seen
    under a bench, a hand), not a person standing there. Where the levels found a person
    (FRAGMENT as tall or more), it is kept and the crowd level's box is not: the levels' finer
    background separates a person from the warm ground under the feet."""
    if len(crowd) == 0:
        return found
    if len(found) == 0:
        return crowd
    replaced, _, belongs, owner = _finer_in_coarser(found, crowd)
    f, c = found.xyxy, crowd.xyxy
    f_height, c_height = f[:, 3] - f[:, 1], c[:, 3] - c[:, 1]
    whole = belongs & (f_height >= FRAGMENT * c_height[owner])
    people = ~replaced & (np.bincount(owner[whole], minlength=len(crowd)) == 0)
    if not people.any():
        return found
    drop = belongs & people[owner]
    assembled = crowd[np.flatnonzero(people)]
    p = assembled.xyxy
    height = p[:, 3] - p[:, 1]
    gap = np.maximum(p[None, :, 0] - f[:, None, 2], f[:, None, 0] - p[None, :, 2])  # found x people, < 0: overlapping columns
    part = (f[:, None, 1] > 0.5 * (p[None, :, 1] + p[None, :, 3])) & (f_height[:, None] < FRAGMENT * height[None, :])
    part &= gap < height[None, :]
    # The legs under a bench or a fence: parts below the person, within its columns and
    # less than half its height under it, take its box down to them.
    legs = part & (gap < 0) & (f[:, None, 1] - p[None, :, 3] < 0.5 * height[None, :]) & (f[:, None, 3] > p[None, :, 3])
    if legs.any():
        p[:, 3] = np.maximum(p[:, 3], np.where(legs, f[:, None, 3], -np.inf).max(axis=0))
    drop |= part.any(axis=1)
    return Detections.concatenate([assembled, found[np.flatnonzero(~drop)]])


def _finer_in_coarser(finer: Detections, coarse: Detections):
    """How ``finer`` detections relate to ``coarse`` ones (both not empty): which coarse
    ones they replace (a finer one nearly as tall lies in it, or several one behind the
    other), which finer ones are kept (not fragments), which lie mostly inside a coarse one
    (``belongs``) and in which (``owner``)."""
    inside = _inside_fraction(finer.xyxy, coarse.xyxy)  # finer x coarse
    owner = np.argmax(inside, axis=1)
    belongs = inside[np.arange(len(finer)), owner] >= INSIDE
    fine_h = finer.xyxy[:, 3] - finer.xyxy[:, 1]
    fine_area = fine_h * (finer.xyxy[:, 2] - finer.xyxy[:, 0])
    coarse_h = coarse.xyxy[:, 3] - coarse.xyxy[:, 1]
    coarse_area = coarse_h * (coarse.xyxy[:, 2] - coarse.xyxy[:, 0])
    tall = belongs & (fine_h >= FULL_HEIGHT * coarse_h[owner])
    parts = np.bincount(owner[belongs], minlength=len(coarse))
    covered = np.bincount(owner[belongs], weights=fine_area[belongs], minlength=len(coarse)) / np.maximum(coarse_area, 1e-9)
    # Several people one behind the other cover the coarse box's rows from its top to its
    # bottom (the near one's feet), each standing on the next one's head; a head and a torso
    # stop short of the (cooler) legs, and pieces of one person cut apart at a cooler band
    # (a coat) leave its rows uncovered.
    stacked = (parts >= 2) & (covered >= COVERED)
    for c in np.flatnonzero(stacked):
        stacked[c] = _rows_covered(finer.xyxy[belongs & (owner == c)]) >= SPAN * coarse_h[c]
    replaced = (np.bincount(owner[tall], minlength=len(coarse)) > 0) | stacked
    take = ~belongs | tall | (belongs & stacked[owner])
    return replaced, take, belongs, owner


def _rows_covered(boxes: np.ndarray) -> float:
    """How many rows (pixels, the length of the union of their spans) ``boxes`` cover."""
    order = np.argsort(boxes[:, 1])
    top, bottom = boxes[order, 1], np.maximum.accumulate(boxes[order, 3])
    starts = np.maximum(top, np.r_[-np.inf, bottom[:-1]])  # each span less what the ones above cover
    return float(np.clip(bottom - starts, 0, None).sum())


def _inside_fraction(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Fraction of the area of each box of ``a`` inside each box of ``b`` (len(a) x len(b))."""
    iw = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    area = np.maximum((a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]), 1e-9)
    return iw * ih / area[:, None]
