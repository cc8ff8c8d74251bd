"""Scoring a detector against the ground truth of a synthetic recording.

Greedy one-to-one matching of boxes at IoU >= 0.5, best pairs first. People hidden more than
35 % behind nearer people (box overlap) are not scored, as in the CityPersons "reasonable"
subset, and a detection overlapping such a person is not counted as false either. People
under ``min_height`` pixels are scored apart (``small_*``)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from fuzzyh_batch.report.matching import iou_matrix

MIN_VISIBLE = 0.65  # people hidden more than 35 % behind nearer people are not scored (CityPersons "reasonable")


@dataclass
class Score:
    hits: int = 0  # true people >= min_height matched at IoU >= 0.5
    misses: int = 0
    false: int = 0  # detections matching no true person (nor overlapping a hidden one)
    small_hits: int = 0  # the same for people under min_height
    small_total: int = 0

    @property
    def recall(self) -> float:
        return self.hits / max(1, self.hits + self.misses)

    @property
    def precision(self) -> float:
        return self.hits / max(1, self.hits + self.false)

    @property
    def small_recall(self) -> float:
        return self.small_hits / max(1, self.small_total)


def visible_fraction(truth) -> np.ndarray:
    """Fraction of each true box not covered by the boxes of nearer people."""
    boxes = np.array([t.box for t in truth], dtype=np.float64).reshape(-1, 4)
    dist = np.array([t.distance_m for t in truth])
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    iw = np.clip(np.minimum(boxes[:, None, 2], boxes[None, :, 2]) - np.maximum(boxes[:, None, 0], boxes[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(boxes[:, None, 3], boxes[None, :, 3]) - np.maximum(boxes[:, None, 1], boxes[None, :, 1]), 0, None)
    hidden = (iw * ih * (dist[None, :] < dist[:, None])).sum(axis=1)
    return 1.0 - np.minimum(1.0, hidden / area)


def match_boxes(truth: np.ndarray, found: np.ndarray, iou: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """The IoU matrix (truth x found) and the (truth, found) index pairs of a greedy
    one-to-one matching at IoU >= ``iou``, best pairs first."""
    m = iou_matrix(truth, found) if len(truth) and len(found) else np.zeros((len(truth), len(found)))
    pairs: list[tuple[int, int]] = []
    used_t = np.zeros(len(truth), bool)
    used_f = np.zeros(len(found), bool)
    for k in np.argsort(-m, axis=None):
        a, b = np.unravel_index(k, m.shape)
        if m[a, b] < iou:
            break
        if not used_t[a] and not used_f[b]:
            used_t[a] = used_f[b] = True
            pairs.append((int(a), int(b)))
    return m, np.array(pairs, dtype=np.int64).reshape(-1, 2)


def score_frames(renderer, detector, frames, *, min_height=8.0, rails_hint=False, iou=0.5) -> Score:
    """Greedy one-to-one matching at IoU >= ``iou`` of the detector's boxes with the truth."""
    score = Score()
    for i in frames:
        truth = renderer.truth(i)
        dets = detector.detect(renderer.frame(i), _hint(renderer, i) if rails_hint else None)
        tb = np.array([t.box for t in truth], dtype=np.float64).reshape(-1, 4)
        heights = np.array([t.height_px for t in truth])
        scored = visible_fraction(truth) >= MIN_VISIBLE if len(truth) else np.zeros(0, bool)
        m, pairs = match_boxes(tb, dets.xyxy, iou)
        hit_t = np.zeros(len(tb), bool)
        hit_d = np.zeros(len(dets), bool)
        hit_t[pairs[:, 0]] = True
        hit_d[pairs[:, 1]] = True
        near_hidden = (m[~scored] > 0).any(axis=0) if (~scored).any() else np.zeros(len(dets), bool)
        big = scored & (heights >= min_height)
        small = scored & (heights < min_height)
        score.hits += int((hit_t & big).sum())
        score.misses += int((~hit_t & big).sum())
        score.small_hits += int((hit_t & small).sum())
        score.small_total += int(small.sum())
        score.false += int((~hit_d & ~near_hidden).sum())
    return score


@dataclass
class FootRowErrors:
    """Foot-row errors (detected box bottom - true box bottom, pixels; + = found lower in the
    image) of the matched people, with the true heights."""

    error_px: np.ndarray
    height_px: np.ndarray

    @property
    def mean(self) -> float:
        return float(self.error_px.mean()) if len(self.error_px) else float("nan")

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.error_px**2))) if len(self.error_px) else float("nan")

    @property
    def count(self) -> int:
        return len(self.error_px)

    @staticmethod
    def concatenate(parts) -> "FootRowErrors":
        parts = list(parts)
        return FootRowErrors(
            np.concatenate([p.error_px for p in parts]) if parts else np.zeros(0),
            np.concatenate([p.height_px for p in parts]) if parts else np.zeros(0),
        )


def foot_row_errors(renderer, detector, frames, *, min_height=8.0, rails_hint=False, iou=0.5) -> FootRowErrors:
    """The foot-row error of each person at least ``min_height`` pixels tall whose feet are in
    view (not cut by the image border, not behind a crest, no nearer person's box over its
    own) and whom the detector finds (IoU >= ``iou``). The truth's bottom edge is the feet's
    projection with pixel centres at integers, the convention of the detectors' boxes."""
    errors, heights = [], []
    for i in frames:
        truth = renderer.truth(i)
        if not truth:
            continue
        dets = detector.detect(renderer.frame(i), _hint(renderer, i) if rails_hint else None)
        tb = np.array([t.box for t in truth], dtype=np.float64).reshape(-1, 4)
        clear = visible_fraction(truth) >= 1.0 - 1e-9
        clear &= np.array([not (t.truncated or t.occluded) and t.height_px >= min_height for t in truth])
        _, pairs = match_boxes(tb, dets.xyxy, iou)
        for a, b in pairs:
            if clear[a]:
                errors.append(dets.xyxy[b, 3] - tb[a, 3])
                heights.append(truth[a].height_px)
    return FootRowErrors(np.array(errors, dtype=np.float64), np.array(heights, dtype=np.float64))


@dataclass
class PhotoScore:
    """Detections against hand-labelled people in one image (see score_labelled)."""

    found: int  # required people matched at IoU >= 0.5
    required: int  # people labelled at least half visible
    false: int  # detections on no person (fragments of a required person count as false)


def score_labelled(truth: np.ndarray, required: np.ndarray, found: np.ndarray, iou: float = 0.5) -> PhotoScore:
    """Score boxes against labelled people. ``truth`` (N x 4) are the people's visible boxes,
    ``required`` which of them must be found (at least half visible). One-to-one greedy
    matching at IoU >= ``iou``; a detection that matches no one is false unless at least half
    of it lies on a person who need not be found (a partly hidden person is an ignore region,
    as in CityPersons); a second box on a required person (a fragment) is false."""
    _, pairs = match_boxes(truth, found, iou)
    matched = np.zeros(len(found), dtype=bool)
    matched[pairs[:, 1]] = True
    hit = np.zeros(len(truth), dtype=bool)
    hit[pairs[:, 0]] = True
    optional = ~np.asarray(required, dtype=bool)
    if len(found) and optional.any():
        iw = np.clip(np.minimum(found[:, None, 2], truth[None, optional, 2]) - np.maximum(found[:, None, 0], truth[None, optional, 0]), 0, None)
        ih = np.clip(np.minimum(found[:, None, 3], truth[None, optional, 3]) - np.maximum(found[:, None, 1], truth[None, optional, 1]), 0, None)
        area = np.maximum((found[:, 2] - found[:, 0]) * (found[:, 3] - found[:, 1]), 1e-9)
        ignored = (iw * ih / area[:, None] >= 0.5).any(axis=1)
    else:
        ignored = np.zeros(len(found), dtype=bool)
    return PhotoScore(int((hit & ~optional).sum()), int((~optional).sum()), int((~matched & ~ignored).sum()))


# The real photos seen otherwise: mirrored left to right and taken nearer or farther (resized),
# as (label, scale, mirrored). A detector that holds up on a photo should on these too.
PHOTO_VARIANTS: tuple[tuple[str, float, bool], ...] = (
    ("orig", 1.0, False),
    ("mirror", 1.0, True),
    ("0.7x", 0.7, False),
    ("0.8x", 0.8, False),
    ("0.9x", 0.9, False),
    ("1.1x", 1.1, False),
    ("1.25x", 1.25, False),
    ("1.5x", 1.5, False),
    ("mirror+1.1x", 1.1, True),
)


def photo_variant(image: np.ndarray, boxes: np.ndarray, scale: float, mirrored: bool) -> tuple[np.ndarray, np.ndarray]:
    """``image`` mirrored left to right (if ``mirrored``), then resized ``scale`` times (area
    averaging down, bilinear up), and its labelled ``boxes`` (N x 4) with it. Pixel centres are
    at integers: a mirrored box edge x is W - 1 - x, a resized one (x + 0.5) * scale - 0.5."""
    boxes = np.array(boxes, dtype=np.float64).reshape(-1, 4)
    if mirrored:
        image = np.ascontiguousarray(image[:, ::-1])
        boxes[:, [0, 2]] = image.shape[1] - 1 - boxes[:, [2, 0]]
    if scale != 1:
        image = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
        boxes = (boxes + 0.5) * scale - 0.5
    return image, boxes


def _hint(renderer, index: int):
    """The rails hint the runner gives a detector: the frame's rails (here the true ones) with
    the camera's pitch offset on them (here the truth's; the runner's is measured)."""
    rails = renderer.rails(index)
    if rails is not None:
        rails.pitch_offset_px = renderer.pitch_offset_px(index)
    return rails
