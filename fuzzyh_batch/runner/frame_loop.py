"""The frame loop of one recording: every frame through the rail finder, the detector, the
estimators and the writers, in frame order.

The per-frame work is four steps of :class:`_FrameSteps` (rails, detect, estimate, write;
the camera's pitch, when measured, with the rails, before any other step sees them; the
tracker, when the pipeline has one, runs with the estimators, in frame order).
Two loops run the same steps and give the same results byte for byte:

- ``plain``: one thread, one frame through all steps, then the next;
- ``threaded``: the reader decodes ahead on a thread of its own, and the detector runs on
  another, each handing frames on through a small bounded queue, while this thread finds the
  rails, runs the estimators and writes. The detector of frame i+1 (OpenCV filters,
  onnxruntime inference: work that releases the GIL) thus overlaps the estimators and writers
  of frame i and the rail finder of frame i+1, and decoding overlaps everything. Each stage
  sees every frame in order and from one thread; the detector gets the rails of the previous
  frame, as in the plain loop; the tracker runs on this thread, in frame order. Memory stays
  bounded by the queues' depth.
- ``auto`` (the default): threaded, unless the recordings running at once on this machine
  leave fewer than two cores each (``--jobs 2`` on two cores): then processes already fill the
  cores and threads would only add hand-overs.

A failing stage is raised as :class:`StageFailure` (which stage, what it raised) after every
earlier frame has been written, so that both loops leave the same partial outputs.
"""

from __future__ import annotations

import os
import queue
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

import numpy as np

from fuzzyh_batch.errors import FuzzyhError
from fuzzyh_batch.pipeline.model import StageConfig
from fuzzyh_batch.types import Detections, DistanceEstimates, Frame, FrameResult, Rails

LOOPS = ("auto", "threaded", "plain")
DEFAULT_LOOP = "auto"
QUEUE_DEPTH = 4  # frames decoded ahead: enough to ride out jitter, little memory
# While one thread runs Python, another that comes back from a GIL-free call (a decode, an
# OpenCV filter) waits up to this long for the GIL: CPython's 5 ms default would stall the
# detector's lane behind the rail finder's Python at every OpenCV call.
THREADED_SWITCH_INTERVAL_S = 0.0002


@dataclass(frozen=True)
class _Section:
    """A part of the pipeline that is not a stage, as error messages name it."""

    where: str


MOTION_STAGE = _Section("motion")


class StageFailure(Exception):
    """A stage raised while processing a frame."""

    def __init__(self, stage: StageConfig | _Section, error: BaseException):
        super().__init__(f"{stage.where}: {error}")
        self.stage = stage
        self.error = error


@dataclass
class RecordingStages:
    """Fresh instances of one recording's stages, each with the configuration that names it."""

    reader: StageConfig
    detector: tuple[StageConfig, Any]
    rails: tuple[StageConfig, Any] | None
    estimators: list[tuple[StageConfig, Any]]
    writers: list[tuple[StageConfig, Any]] = field(default_factory=list)
    tracker: tuple[StageConfig, Any] | None = None
    pitch: Any = None  # a fuzzyh_batch.motion.RailPitch: sets each frame's rails' pitch offset


class FrameCounter:
    """Frames and detections written so far; calls ``report(frames)`` with the frames done since
    the last call, at most every ``interval_s`` (and once at the end, from :meth:`flush`)."""

    def __init__(self, report: Callable[[int], None] | None = None, interval_s: float = 0.5):
        self.frames = 0
        self.detections = 0
        self._report = report
        self._interval = interval_s
        self._reported = 0
        self._next = time.monotonic() + interval_s

    def add(self, detections: int) -> None:
        self.frames += 1
        self.detections += detections
        if self._report is not None and time.monotonic() >= self._next:
            self.flush()

    def flush(self) -> None:
        if self._report is not None and self.frames > self._reported:
            self._report(self.frames - self._reported)
            self._reported = self.frames
            self._next = time.monotonic() + self._interval


class _FrameSteps:
    """The per-frame work of one recording's stages; each method raises :class:`StageFailure`
    naming the stage that failed."""

    def __init__(self, stages: RecordingStages):
        self.reader = stages.reader
        self._rails = stages.rails
        self._find = stages.rails[1].find if stages.rails is not None else None
        self._pitch = stages.pitch
        self._detector_cfg, detector = stages.detector
        self._detect = detector.detect
        self._last_rails: Rails | None = None  # the latest rails found before this frame
        self._estimators = [(cfg, cfg.name, est.estimate) for cfg, est in stages.estimators]
        self._tracker = stages.tracker
        self._writers = [(cfg, w.write) for cfg, w in stages.writers]

    def rails(self, frame: Frame) -> Rails | None:
        if self._find is None:
            return None
        try:
            rails = self._find(frame)
        except Exception as exc:
            raise StageFailure(self._rails[0], exc) from exc
        if self._pitch is not None:  # on the rail finder's rails, whichever finder it is
            try:
                self._pitch.frame(frame, rails)
            except Exception as exc:
                raise StageFailure(MOTION_STAGE, exc) from exc
        return rails

    def detect(self, frame: Frame, previous_rails: Rails | None) -> Detections:
        """The detector on ``frame``, hinted with the rails of the last frame that had any
        (``previous_rails``: those of the frame before this one)."""
        if previous_rails is not None:
            self._last_rails = previous_rails
        try:
            return self._detect(frame, self._last_rails)
        except Exception as exc:
            raise StageFailure(self._detector_cfg, exc) from exc

    def estimate(self, frame: Frame, dets: Detections, rails: Rails | None) -> FrameResult:
        """Every estimator's distances, on-track flags, and the tracker's ids of the detections."""
        estimates: dict[str, DistanceEstimates] = {}
        for cfg, name, run in self._estimators:
            try:
                result = run(frame, dets, rails)
                if len(result) != len(dets):
                    raise FuzzyhError(f"gave {len(result)} distances for {len(dets)} detections")
            except Exception as exc:
                raise StageFailure(cfg, exc) from exc
            result.estimator = name
            estimates[name] = result.sanitised()
        on_track = None
        if rails is not None:
            if len(dets):
                foot = dets.foot_points
                on_track = rails.contains(foot[:, 0], foot[:, 1])
            else:
                on_track = np.zeros(0, dtype=bool)
        result = FrameResult(frame, dets, rails, estimates, on_track)
        if self._tracker is not None:
            cfg, tracker = self._tracker
            try:
                ids = np.asarray(tracker.update(result), dtype=np.int64)
                if ids.shape != (len(dets),):
                    raise FuzzyhError(f"gave {ids.size} track ids for {len(dets)} detections")
            except Exception as exc:
                raise StageFailure(cfg, exc) from exc
            dets.track_id = ids
        return result

    def write(self, result: FrameResult) -> None:
        for cfg, run in self._writers:
            try:
                run(result)
            except Exception as exc:
                raise StageFailure(cfg, exc) from exc


def choose_loop(loop: str, recordings_at_once: int = 1) -> str:
    """The loop that ``loop`` means with this many recordings running at once on this machine."""
    if loop != "auto":
        return loop
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return "threaded" if cores >= 2 * max(1, recordings_at_once) else "plain"


def run_frames(stages: RecordingStages, frames: Iterable[Frame], counter: FrameCounter, loop: str = DEFAULT_LOOP) -> None:
    """Run every frame through the stages; raises :class:`StageFailure` on the first failure,
    after every earlier frame has been written."""
    loop = choose_loop(loop)
    if loop == "plain":
        _plain(stages, frames, counter)
    elif loop == "threaded":
        _threaded(stages, frames, counter)
    else:
        raise ValueError(f"unknown frame loop {loop!r}; loops: {', '.join(LOOPS)}")


def _plain(stages: RecordingStages, frames: Iterable[Frame], counter: FrameCounter) -> None:
    steps = _FrameSteps(stages)
    iterator = iter(frames)
    previous: Rails | None = None
    while True:
        try:
            frame = next(iterator)
        except StopIteration:
            return
        except Exception as exc:
            raise StageFailure(stages.reader, exc) from exc
        rails = steps.rails(frame)
        dets = steps.detect(frame, previous)
        previous = rails
        steps.write(steps.estimate(frame, dets, rails))
        counter.add(len(dets))


# --- the threaded loop ---------------------------------------------------------------------

_END = object()  # no more frames


class _Failed:
    """Travels down a queue in place of the frame whose step failed."""

    __slots__ = ("error",)

    def __init__(self, error: StageFailure):
        self.error = error


class _Lanes:
    """Threads joined by bounded queues, with a stop flag that unblocks them all."""

    def __init__(self):
        self.stop = threading.Event()
        self.threads: list[threading.Thread] = []

    def put(self, q: queue.Queue, item: Any) -> bool:
        while not self.stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def get(self, q: queue.Queue) -> Any:
        while not self.stop.is_set():
            try:
                return q.get(timeout=0.1)
            except queue.Empty:
                continue
        return _END

    def start(self, name: str, target: Callable[[], None]) -> None:
        thread = threading.Thread(target=target, name=f"fuzzyh-{name}", daemon=True)
        thread.start()
        self.threads.append(thread)

    def close(self) -> None:
        self.stop.set()
        for thread in self.threads:
            thread.join()


def _threaded(stages: RecordingStages, frames: Iterable[Frame], counter: FrameCounter, depth: int = QUEUE_DEPTH) -> None:
    steps = _FrameSteps(stages)
    lanes = _Lanes()
    to_main, to_detector = queue.Queue(depth), queue.Queue(depth)  # decoded frames
    hints = queue.Queue(depth)  # each frame's rails, from this thread to the detector's
    detections = queue.Queue(depth)

    def read() -> None:
        item: Any = _END
        try:
            for frame in frames:
                if not (lanes.put(to_detector, frame) and lanes.put(to_main, frame)):
                    return
        except Exception as exc:
            item = _Failed(StageFailure(stages.reader, exc))
        lanes.put(to_detector, item)
        lanes.put(to_main, item)

    def detect() -> None:
        first = True
        while True:
            frame = lanes.get(to_detector)
            if frame is _END or isinstance(frame, _Failed):
                return
            previous = None if first else lanes.get(hints)  # the rails of the frame before
            if previous is _END:
                return
            first = False
            try:
                dets: Any = steps.detect(frame, previous)
            except StageFailure as exc:
                lanes.put(detections, _Failed(exc))
                return
            if not lanes.put(detections, dets):
                return

    previous_interval = sys.getswitchinterval()
    sys.setswitchinterval(min(previous_interval, THREADED_SWITCH_INTERVAL_S))
    try:
        lanes.start("reader", read)
        lanes.start("detector", detect)
        while True:
            frame = lanes.get(to_main)
            if frame is _END:
                return
            if isinstance(frame, _Failed):
                raise frame.error
            rails = steps.rails(frame)
            lanes.put(hints, rails)
            dets = lanes.get(detections)
            if isinstance(dets, _Failed):
                raise dets.error
            steps.write(steps.estimate(frame, dets, rails))
            counter.add(len(dets))
    finally:
        lanes.close()
        sys.setswitchinterval(previous_interval)
