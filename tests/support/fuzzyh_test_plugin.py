"""Stages the core tests use: a pinhole estimator whose value is easy to check by hand, and a
detector that fails on a chosen frame (to test that a broken recording fails alone)."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from fuzzyh_batch import hookimpl
from fuzzyh_batch.params import StageParams
from fuzzyh_batch.types import Detections, DistanceEstimates


class FocalParams(StageParams):
    focal_px: float = Field(1000.0, gt=0, description="focal length, pixels")
    height_m: float = Field(1.75, gt=0, description="object height, metres")


class FocalEstimator:
    """distance = focal_px * height_m / box height in pixels."""

    def __init__(self, params: FocalParams):
        self.params = params
        self.estimated = 0

    def counts(self):  # for the manifest (the runner's Counting protocol)
        return {"estimated": self.estimated}

    def estimate(self, frame, detections, rails):
        self.estimated += len(detections)
        with np.errstate(divide="ignore"):
            metres = self.params.focal_px * self.params.height_m / detections.heights
        return DistanceEstimates("focal", metres)


class FailingParams(StageParams):
    fail_at: int = Field(3, ge=0, description="frame index at which to raise")


class FailingDetector:
    def __init__(self, params: FailingParams):
        self.params = params
        self.frames_seen = 0

    def detect(self, frame, rails_hint):
        if frame.index == self.params.fail_at:
            raise RuntimeError(f"detector broke on frame {frame.index}")
        self.frames_seen += 1
        return Detections([[1, 2, 3, 4]], [0.5], ["person"])

    def counts(self):
        return {"frames_seen": self.frames_seen}


@hookimpl
def register_estimators(register):
    register("focal", FocalEstimator, description="Test estimator: focal * height / box height", params=FocalParams)


@hookimpl
def register_detectors(register):
    register("failing", FailingDetector, description="Test detector that raises at a chosen frame", params=FailingParams)
