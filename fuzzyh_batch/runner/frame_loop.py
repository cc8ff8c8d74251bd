"""The frame loop of one recording: every frame through the rail finder, the detector, the
estimators and the writers, in frame order.

The per-frame work is four steps (rails, detect, estimate, write), each a small function of
one frame's :class:`_Work`. Two loops run the same steps and give the same results byte for
byte:

- ``plain``: one thread, one frame through all steps, then the next;
- ``threaded``: decoding and each step on its own thread, joined by small bounded queues, so
  that the work that releases the GIL (OpenCV decoding and image operations, onnxruntime
  inference, compression and file writes) overlaps the rest. Each stage still sees every frame
  in order and from one thread, and the detector the rails of the previous frame, as in the
  plain loop. Memory stays bounded by the queues' depth.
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
QUEUE_DEPTH = 4  # frames in flight between two steps: enough to ride out jitter, little memory
# While several threads run Python, one that comes back from a GIL-free call (a decode, an
# OpenCV filter) waits up to this long for the GIL: CPython's 5 ms default would stall the
# image lanes behind the Python-heavy ones.
THREADED_SWITCH_INTERVAL_S = 0.0005


class StageFailure(Exception):
    """A stage raised while processing a frame."""

    def __init__(self, stage: StageConfig, error: BaseException):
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


@dataclass(slots=True)
class _Work:
    """One frame on its way through the steps."""

    frame: Frame
    rails: Rails | None = None
    detections: Detections | None = None
    result: FrameResult | None = None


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


def _steps(stages: RecordingStages) -> list[Callable[[_Work], None]]:
    """The per-frame steps, in the order they run on a frame."""
    steps: list[Callable[[_Work], None]] = []
    if stages.rails is not None:
        rails_cfg, finder = stages.rails
        find = finder.find

        def find_rails(work: _Work) -> None:
            try:
                work.rails = find(work.frame)
            except Exception as exc:
                raise StageFailure(rails_cfg, exc) from exc

        steps.append(find_rails)

    detector_cfg, detector = stages.detector
    detect = detector.detect
    last_rails: list[Rails | None] = [None]  # the latest rails found before this frame

    def detect_objects(work: _Work) -> None:
        try:
            work.detections = detect(work.frame, last_rails[0])
        except Exception as exc:
            raise StageFailure(detector_cfg, exc) from exc
        if work.rails is not None:
            last_rails[0] = work.rails

    steps.append(detect_objects)

    estimators = [(cfg, cfg.name, est.estimate) for cfg, est in stages.estimators]

    def estimate(work: _Work) -> None:
        dets, rails = work.detections, work.rails
        estimates: dict[str, DistanceEstimates] = {}
        for cfg, name, run in estimators:
            try:
                result = run(work.frame, dets, rails)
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
        work.result = FrameResult(work.frame, dets, rails, estimates, on_track)

    steps.append(estimate)

    writers = [(cfg, w.write) for cfg, w in stages.writers]

    def write(work: _Work) -> None:
        result = work.result
        for cfg, run in writers:
            try:
                run(result)
            except Exception as exc:
                raise StageFailure(cfg, exc) from exc

    steps.append(write)
    return steps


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
    steps = _steps(stages)
    iterator = iter(frames)
    while True:
        try:
            frame = next(iterator)
        except StopIteration:
            return
        except Exception as exc:
            raise StageFailure(stages.reader, exc) from exc
        work = _Work(frame)
        for step in steps:
            step(work)
        counter.add(len(work.detections))


# --- the threaded loop ---------------------------------------------------------------------

_END = object()  # no more frames


class _Failed:
    """Travels down the queues in place of a frame whose step failed."""

    __slots__ = ("error",)

    def __init__(self, error: StageFailure):
        self.error = error


class _Lanes:
    """Threads joined by bounded queues, with a stop flag that unblocks them all."""

    def __init__(self, depth: int):
        self.depth = depth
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
    *upstream, write = _steps(stages)
    lanes = _Lanes(depth)
    queues = [queue.Queue(depth) for _ in range(len(upstream) + 1)]

    def read() -> None:
        out = queues[0]
        try:
            for frame in frames:
                if not lanes.put(out, _Work(frame)):
                    return
        except Exception as exc:
            lanes.put(out, _Failed(StageFailure(stages.reader, exc)))
            return
        lanes.put(out, _END)

    def lane(step: Callable[[_Work], None], source: queue.Queue, out: queue.Queue) -> Callable[[], None]:
        def run() -> None:
            while True:
                work = lanes.get(source)
                if work is _END or isinstance(work, _Failed):
                    lanes.put(out, work)
                    return
                try:
                    step(work)
                except StageFailure as exc:
                    lanes.put(out, _Failed(exc))
                    return
                if not lanes.put(out, work):
                    return

        return run

    previous_interval = sys.getswitchinterval()
    sys.setswitchinterval(min(previous_interval, THREADED_SWITCH_INTERVAL_S))
    try:
        lanes.start("reader", read)
        for i, step in enumerate(upstream):
            lanes.start(step.__name__, lane(step, queues[i], queues[i + 1]))
        last = queues[-1]
        while True:
            work = lanes.get(last)
            if work is _END:
                return
            if isinstance(work, _Failed):
                raise work.error
            write(work)
            counter.add(len(work.detections))
    finally:
        lanes.close()
        sys.setswitchinterval(previous_interval)
