"""Scoring a detector against the ground truth of a synthetic recording.

Greedy one-to-one matching of boxes at IoU >= 0.5, best pairs first. People hidden more than
35 % behind nearer people (box overlap) are not scored, as in the CityPersons "reasonable"
subset, and a detection overlapping such a person is not counted as false either. People
under ``min_height`` pixels are scored apart (``small_*``)."""

from __future__ import annotations

from dataclasses import dataclass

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


def score_frames(renderer, detector, frames, *, min_height=8.0, rails_hint=False, iou=0.5) -> Score:
    """Greedy one-to-one matching at IoU >= ``iou`` of the detector's boxes with the truth."""
    score = Score()
    for i in frames:
        truth = renderer.truth(i)
        dets = detector.detect(renderer.frame(i), renderer.rails(i) if rails_hint else None)
        tb = np.array([t.box for t in truth], dtype=np.float64).reshape(-1, 4)
        heights = np.array([t.height_px for t in truth])
        scored = visible_fraction(truth) >= MIN_VISIBLE if len(truth) else np.zeros(0, bool)
        m = iou_matrix(tb, dets.xyxy) if len(tb) and len(dets) else np.zeros((len(tb), len(dets)))
        hit_t = np.zeros(len(tb), bool)
        hit_d = np.zeros(len(dets), bool)
        for k in np.argsort(-m, axis=None):
            a, b = np.unravel_index(k, m.shape)
            if m[a, b] < iou:
                break
            if not hit_t[a] and not hit_d[b]:
                hit_t[a] = hit_d[b] = True
        near_hidden = (m[~scored] > 0).any(axis=0) if (~scored).any() else np.zeros(len(dets), bool)
        big = scored & (heights >= min_height)
        small = scored & (heights < min_height)
        score.hits += int((hit_t & big).sum())
        score.misses += int((~hit_t & big).sum())
        score.small_hits += int((hit_t & small).sum())
        score.small_total += int(small.sum())
        score.false += int((~hit_d & ~near_hidden).sum())
    return score
