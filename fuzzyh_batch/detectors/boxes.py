"""Box helpers shared by the detectors: class-aware NMS and merging of detection sets."""

from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np

from fuzzyh_batch.types import Detections


def to_frame(xyxy: np.ndarray, origin: tuple[float, float], scale: float) -> np.ndarray:
    """Boxes in an image that is a crop of the frame starting at ``origin`` (frame pixels)
    enlarged ``scale`` times, mapped to frame pixels. Coordinates put pixel centres at
    integers (OpenCV's convention, also that of ``cv2.resize``)."""
    if origin == (0.0, 0.0) and scale == 1.0:
        return xyxy.astype(np.float64)
    out = (xyxy.astype(np.float64) + 0.5) / scale - 0.5
    out += np.array([origin[0], origin[1], origin[0], origin[1]])
    return out


def nms(xyxy: np.ndarray, score: np.ndarray, class_id: np.ndarray, iou_threshold: float, max_keep: int = 0) -> np.ndarray:
    """Indices of the boxes kept by non-maximum suppression within each class, best score
    first (OpenCV's ``NMSBoxesBatched``). ``max_keep`` > 0 caps how many are kept."""
    if len(xyxy) == 0:
        return np.zeros(0, dtype=np.int64)
    xywh = np.empty((len(xyxy), 4), dtype=np.float32)
    xywh[:, :2] = xyxy[:, :2]
    xywh[:, 2:] = xyxy[:, 2:] - xyxy[:, :2]
    keep = cv2.dnn.NMSBoxesBatched(
        xywh, score.astype(np.float32), class_id.astype(np.int32), -np.inf, float(iou_threshold), top_k=int(max_keep)
    )
    return np.asarray(keep, dtype=np.int64).reshape(-1)


def merge(parts: Sequence[Detections], iou_threshold: float) -> Detections:
    """One set from several (e.g. the full frame and enlarged crops of it): duplicates of the
    same label, overlapping by more than ``iou_threshold``, are reduced to the best-scored one."""
    dets = Detections.concatenate(parts)
    if len(dets) < 2:
        return dets
    _, class_id = np.unique(dets.label.astype(str), return_inverse=True)
    keep = np.sort(nms(dets.xyxy, dets.score, class_id, iou_threshold))
    return dets[keep]
