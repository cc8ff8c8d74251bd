"""A warm-blob detector by a global threshold: every connected region brighter than ``level``
(or Otsu's threshold) within the size limits is an object.

Simple on purpose: it is the worked example of docs/plugins.md. It works well on clean footage
with a uniform cold background; use the built-in ``hotspot`` detector for real night footage.
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np
from pydantic import Field

from fuzzyh_batch import hookimpl
from fuzzyh_batch.params import StageParams
from fuzzyh_batch.types import Detections, Frame, Rails


class ThresholdParams(StageParams):
    level: float | Literal["otsu"] = Field(
        "otsu", description="grey level above which a pixel is warm (image counts), or 'otsu' to choose it per frame"
    )
    min_area: int = Field(4, ge=1, description="smallest object, pixels")
    max_area: int = Field(100_000, ge=1, description="largest object, pixels")
    label: str = Field("person", description="label given to every object")


class ThresholdDetector:
    def __init__(self, params: ThresholdParams):
        self.params = params

    def detect(self, frame: Frame, rails_hint: Rails | None) -> Detections:
        image = frame.image
        if image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        if image.dtype != np.uint8:  # 16-bit: scale to 8 bits for Otsu and a common level unit
            image = cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX, dtype=cv2.CV_8U)
        if self.params.level == "otsu":
            _, mask = cv2.threshold(image, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
        else:
            _, mask = cv2.threshold(image, float(self.params.level), 255, cv2.THRESH_BINARY)
        count, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        stats = stats[1:]  # label 0 is the background
        area = stats[:, cv2.CC_STAT_AREA]
        keep = (area >= self.params.min_area) & (area <= self.params.max_area)
        stats = stats[keep]
        x, y = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
        w, h = stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]
        xyxy = np.stack([x, y, x + w, y + h], axis=1).astype(np.float64)
        # score: how full the box is (people are compact, noise streaks are not)
        score = stats[:, cv2.CC_STAT_AREA] / np.maximum(w * h, 1)
        return Detections(xyxy, score, [self.params.label] * len(xyxy))


@hookimpl
def register_detectors(register):
    register(
        "threshold",
        ThresholdDetector,
        description="Warm blobs above a global grey level (or Otsu's): the plugin tutorial's example",
        params=ThresholdParams,
    )
