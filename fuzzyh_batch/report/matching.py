"""Pairing detections with true objects, frame by frame.

Within each (recording, frame), candidate pairs are those whose boxes overlap with an IoU of at
least ``iou_threshold``; for tiny boxes (far objects, a few pixels tall, where one pixel of box
error ruins the IoU) a pair also counts when the foot points are within
``max(foot_tolerance_px, 0.5 * true box height)``. Pairs are taken greedily: IoU pairs by
decreasing IoU first, then foot-point pairs by increasing foot distance; each detection and
each true object is used at most once.

A true object whose foot point lies inside the box of a nearer true object has its feet hidden:
no detector can see where it meets the track, so its distance errors measure the occlusion, not
the estimator. Such pairs count for recall and precision but are left out of the distance errors
(and counted apart).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from fuzzyh_batch.report.data import Table


@dataclass(frozen=True)
class MatchConfig:
    iou_threshold: float = 0.3
    tiny_box_px: float = 12.0  # box height below which the foot-point fallback applies
    foot_tolerance_px: float = 3.0


@dataclass
class Matches:
    """Index pairs into the detections and the truth table, and how each pair was made."""

    detection: np.ndarray  # (M,) int
    truth: np.ndarray  # (M,) int
    by_foot: np.ndarray  # (M,) bool: matched by the foot-point fallback, not by IoU
    foot_hidden: np.ndarray | None = None  # (M,) bool: the true object's feet are hidden by a nearer one

    @property
    def measurable(self) -> np.ndarray:
        """(M,) bool: pairs whose distance errors count."""
        return np.ones(len(self), dtype=bool) if self.foot_hidden is None else ~self.foot_hidden

    def __len__(self) -> int:
        return len(self.detection)


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of every box of a (N, 4) with every box of b (M, 4), xyxy."""
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 2], b[None, :, 2])
    y2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(union > 0, inter / union, 0.0)


def _groups(table: Table) -> dict[tuple[str, int], np.ndarray]:
    out: dict[tuple[str, int], list[int]] = defaultdict(list)
    for i, key in enumerate(zip(table.recording.tolist(), table.frame.tolist())):
        out[key].append(i)
    return {k: np.asarray(v) for k, v in out.items()}


def match_frame(det_xyxy, det_foot, true_xyxy, true_foot, config: MatchConfig) -> list[tuple[int, int, bool]]:
    """Greedy pairs (detection index, truth index, by_foot) within one frame."""
    iou = iou_matrix(det_xyxy, true_xyxy)
    foot = np.linalg.norm(det_foot[:, None, :] - true_foot[None, :, :], axis=2)
    det_h = det_xyxy[:, 3] - det_xyxy[:, 1]
    true_h = true_xyxy[:, 3] - true_xyxy[:, 1]
    tiny = (det_h[:, None] < config.tiny_box_px) | (true_h[None, :] < config.tiny_box_px)
    tolerance = np.maximum(config.foot_tolerance_px, 0.5 * true_h)[None, :]
    by_iou = iou >= config.iou_threshold
    by_foot = ~by_iou & tiny & (foot <= tolerance)
    di, ti = np.nonzero(by_iou | by_foot)
    # IoU pairs first (best IoU first), then foot pairs (nearest first)
    is_iou = by_iou[di, ti]
    order = np.lexsort((np.where(is_iou, 0.0, foot[di, ti]), np.where(is_iou, -iou[di, ti], 0.0), ~is_iou))
    used_d, used_t, pairs = set(), set(), []
    for k in order:
        d, t = int(di[k]), int(ti[k])
        if d in used_d or t in used_t:
            continue
        used_d.add(d)
        used_t.add(t)
        pairs.append((d, t, bool(by_foot[d, t])))
    return pairs


def hidden_feet(truth: Table, margin_px: float = 0.5) -> np.ndarray:
    """(N,) bool per true object: its foot point lies inside (within ``margin_px``) the box of a
    nearer true object of the same frame."""
    hidden = np.zeros(len(truth), dtype=bool)
    for idx in _groups(truth).values():
        if len(idx) < 2:
            continue
        box, foot, dist = truth.xyxy[idx], truth.foot[idx], truth.distance_m[idx]
        inside = (
            (foot[:, None, 0] >= box[None, :, 0] - margin_px) & (foot[:, None, 0] <= box[None, :, 2] + margin_px)
            & (foot[:, None, 1] >= box[None, :, 1] - margin_px) & (foot[:, None, 1] <= box[None, :, 3] + margin_px)
        )  # fmt: skip
        nearer = dist[None, :] < dist[:, None]
        hidden[idx] = (inside & nearer).any(axis=1)
    return hidden


def match(detections: Table, truth: Table, config: MatchConfig = MatchConfig()) -> Matches:
    det_groups = _groups(detections)
    pairs_d, pairs_t, pairs_f = [], [], []
    for key, t_idx in _groups(truth).items():
        d_idx = det_groups.get(key)
        if d_idx is None:
            continue
        for d, t, f in match_frame(detections.xyxy[d_idx], detections.foot[d_idx], truth.xyxy[t_idx], truth.foot[t_idx], config):
            pairs_d.append(d_idx[d])
            pairs_t.append(t_idx[t])
            pairs_f.append(f)
    pairs_t = np.asarray(pairs_t, dtype=np.int64)
    return Matches(np.asarray(pairs_d, dtype=np.int64), pairs_t, np.asarray(pairs_f, dtype=bool), hidden_feet(truth)[pairs_t])
