"""Stages the core tests use: a pinhole estimator whose value is easy to check by hand, a
detector that fails on a chosen frame (to test that a broken recording fails alone), one that
kills its process (a worker dying), and a rails/detector pair that checks frame order."""

from __future__ import annotations

import os
import signal

import numpy as np
from pydantic import Field

from fuzzyh_batch import hookimpl
from fuzzyh_batch.params import StageParams
from fuzzyh_batch.types import Detections, DistanceEstimates, Rails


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
    register("crashing", CrashingDetector, description="Test detector that kills its process at a chosen frame", params=CrashParams)
    register("hint-echo", HintEchoDetector, description="Test detector whose score tells the frame of its rails hint")


class CrashParams(StageParams):
    at: int = Field(2, ge=0, description="frame index at which the process kills itself")
    always: list[str] = Field([], description="recordings whose every attempt kills its process")
    once: list[str] = Field([], description="recordings whose first attempt kills its process")
    marker_dir: str = Field("", description="folder where a crash once is remembered")


class CrashingDetector:
    """Kills its own process with SIGKILL at a chosen frame of chosen recordings, as the
    kernel's out-of-memory killer would: the worker dies without a Python exception."""

    def __init__(self, params: CrashParams):
        self.params = params

    def detect(self, frame, rails_hint):
        p = self.params
        if frame.index == p.at:
            marker = os.path.join(p.marker_dir, f"{frame.recording}.crashed")
            if frame.recording in p.always or (frame.recording in p.once and not os.path.exists(marker)):
                open(marker, "w").close()
                os.kill(os.getpid(), signal.SIGKILL)
        return Detections([[1, 2, 3, 4]], [0.5], ["person"])


class FrameOrderParams(StageParams):
    fail_at: int | None = Field(None, ge=0, description="frame index at which to raise")
    crash_at: int | None = Field(None, ge=0, description="frame index at which the finder kills its process (SIGKILL)")


class FrameOrderRails:
    """Rails that remember the last frame they saw and fail if frames come out of order; the
    frame index is carried in ``clearance_m`` so that a detector can tell which frame its hint
    came from."""

    def __init__(self, params: FrameOrderParams):
        self.params = params
        self.last_index = -1
        self.tally = {"frames": 0, "without_rails": 0}

    def counts(self):  # for the manifest, from whichever process the finder ran in
        return dict(self.tally)

    def find(self, frame):
        if frame.index == self.params.fail_at:
            raise RuntimeError(f"rails broke on frame {frame.index}")
        if frame.index == self.params.crash_at:
            os.kill(os.getpid(), signal.SIGKILL)
        if frame.index <= self.last_index:
            raise RuntimeError(f"frame {frame.index} after frame {self.last_index}")
        self.last_index = frame.index
        self.tally["frames"] += 1
        if frame.index % 3 == 2:
            self.tally["without_rails"] += 1
            return None  # a frame without rails: the hint stays the last rails found
        return Rails([[40, 10], [20, 110]], [[80, 10], [140, 110]], clearance_m=float(frame.index))


class HintEchoDetector:
    """One box whose score is 1 / (2 + the frame index of its rails hint) (0.5 for no hint), and
    which fails if frames come out of order: shows in the CSV which rails each frame was given."""

    def __init__(self, params):
        self.last_index = -1

    def detect(self, frame, rails_hint):
        if frame.index <= self.last_index:
            raise RuntimeError(f"frame {frame.index} after frame {self.last_index}")
        self.last_index = frame.index
        hint = -1.0 if rails_hint is None else rails_hint.clearance_m
        return Detections([[60, 40, 70, 100]], [1.0 / (3.0 + hint)], ["person"])


@hookimpl
def register_rail_finders(register):
    register("frame-order", FrameOrderRails, description="Test rails that check frame order and carry the frame index", params=FrameOrderParams)
