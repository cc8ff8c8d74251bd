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
  sees every frame in order and from one thread; the detector gets the frame's own rails, as
  in the plain loop (so this thread finds frame i+1's rails while the detector works on frame
  i); the tracker runs on this thread, in frame order. Memory stays
  bounded by the queues' depth.
- ``rails-process``: the rail finder runs in a process of its own, forked from this one when
  the recording starts, a few frames ahead of the rest; the reader decodes ahead on a thread,
  and this thread detects, measures the pitch on the rails that come back, estimates and
  writes. After the first frames (``PITCH_HANDOVER_FRAME``) the pitch meter, with its state,
  moves to the finder's process when, by the CPU time both processes took a frame, that
  makes the busier one lighter (:func:`pitch_goes_to_finder`); it then sets the pitch on the
  rails before they come back, and its counts come back at the end. The rail finder and
  the detector are mostly Python and small NumPy calls that hold the GIL, so threads cannot run
  them at once; two processes can. Frames go to the finder (their pixels through memory both
  processes share, the rest pickled) and its rails come back through pipes, so it computes
  exactly what it computes in this process. The detector gets the frame's own rails, as in
  the plain loop: this thread detects on frame i while the finder works on frame i+1. The finder's counts
  come back when the recording ends, and a finder that fails or dies fails the recording as
  ``rails (...)`` after the frames before. Linux only (``fork``).
- ``auto`` (the default): ``rails-process`` when the pipeline has a rail finder, Linux can
  fork and this process runs no other Python thread (a fork copies only the forking thread:
  a lock another thread holds at that moment, a Dask worker's event loop writing to stderr
  say, stays held in the child for good), else threaded; plain when the recordings running
  at once on this machine leave fewer than two cores each (``--jobs 2`` on two cores): then
  processes already fill the cores and more lanes would only add hand-overs.

Every loop runs OpenCV single-threaded (:func:`single_threaded_opencv`).

A failing stage is raised as :class:`StageFailure` (which stage, what it raised) after every
earlier frame has been written, so that both loops leave the same partial outputs.
"""

from __future__ import annotations

import math
import mmap
import os
import pickle
import queue
import signal
import sys
import threading
import time
import traceback
from collections import Counter
from contextlib import contextmanager
from dataclasses import dataclass, field
from multiprocessing import Pipe
from multiprocessing.connection import Connection
from typing import Any, Callable, Iterable, Iterator

import cv2
import numpy as np

from fuzzyh_batch.errors import FuzzyhError
from fuzzyh_batch.pipeline.model import StageConfig
from fuzzyh_batch.stages import read_counts
from fuzzyh_batch.types import Detections, DistanceEstimates, Frame, FrameResult, Rails

LOOPS = ("auto", "rails-process", "threaded", "plain")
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
    # what a stage counted where it ran in another process (the rails-process loop), by
    # id() of its instance here, whose own counts() saw no frame
    counted_elsewhere: dict[int, dict[str, int]] = field(default_factory=dict)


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
        self._last_rails: Rails | None = None  # the latest rails found, up to this frame
        self._estimators = [(cfg, cfg.name, est.estimate) for cfg, est in stages.estimators]
        self._tracker = stages.tracker
        self._writers = [(cfg, w.write) for cfg, w in stages.writers]

    def rails(self, frame: Frame) -> Rails | None:
        """The frame's rails with the camera's pitch set on them."""
        return self.pitch(frame, self.find_rails(frame))

    def find_rails(self, frame: Frame) -> Rails | None:
        if self._find is None:
            return None
        try:
            return self._find(frame)
        except Exception as exc:
            raise StageFailure(self._rails[0], exc) from exc

    def pitch(self, frame: Frame, rails: Rails | None) -> Rails | None:
        """``rails`` with the pitch meter's estimate set on them, when it runs."""
        if self._pitch is not None and self._find is not None:  # on the rail finder's rails, whichever finder it is
            self.measure_pitch(self._pitch, frame, rails)
        return rails

    @staticmethod
    def measure_pitch(meter: Any, frame: Frame, rails: Rails | None) -> None:
        try:
            meter.frame(frame, rails)
        except Exception as exc:
            raise StageFailure(MOTION_STAGE, exc) from exc

    def detect(self, frame: Frame, rails: Rails | None) -> Detections:
        """The detector on ``frame``, hinted with its own ``rails`` (their camera pitch
        included), or when it has none with those of the last frame that had any."""
        if rails is not None:
            self._last_rails = rails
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


def choose_loop(loop: str, recordings_at_once: int = 1, has_rails: bool = True, threads: int | None = None) -> str:
    """The loop that ``loop`` means with this many recordings running at once on this machine,
    for a pipeline with or without a rail finder, in a process running ``threads`` Python
    threads (default: as many as run now)."""
    if loop != "auto":
        return loop
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if cores < 2 * max(1, recordings_at_once):
        return "plain"
    alone = (threading.active_count() if threads is None else threads) == 1
    return "rails-process" if has_rails and can_fork() and alone else "threaded"


def can_fork() -> bool:
    """Whether the rail finder can run in a forked process: Linux (macOS can fork, but its
    system frameworks are not safe to use in a forked child)."""
    return hasattr(os, "fork") and sys.platform.startswith("linux")


def run_frames(stages: RecordingStages, frames: Iterable[Frame], counter: FrameCounter, loop: str = DEFAULT_LOOP) -> None:
    """Run every frame through the stages; raises :class:`StageFailure` on the first failure,
    after every earlier frame has been written."""
    loop = choose_loop(loop, has_rails=stages.rails is not None)
    with single_threaded_opencv():
        _run_loop(stages, frames, counter, loop)


@contextmanager
def single_threaded_opencv() -> Iterator[None]:
    """OpenCV without its worker threads while a recording runs, in every loop. On 640x480
    frames its parallel filters cost twice their wall time in CPU for no gain in speed: the
    hot-spot detector alone took 2.3 ms a frame single-threaded against 2.7 with OpenCV's
    threads on two cores, and the plain and threaded loops ran 0-23 % faster. Where lanes run at
    once (the threaded loop's, the rail finder's process, which inherits the setting) the threads
    would only take CPU from the other lane; ``--jobs`` is how a batch uses more cores.

    Nothing is called when OpenCV is single-threaded already: in a process forked from one
    whose OpenCV had worker threads, resizing its pool waits for good on the threads the fork
    did not copy (so processes are forked inside this, see executors.LocalProcesses)."""
    opencv_threads = cv2.getNumThreads()
    if opencv_threads == 1:
        yield
        return
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(opencv_threads)


def _run_loop(stages: RecordingStages, frames: Iterable[Frame], counter: FrameCounter, loop: str) -> None:
    if loop == "plain":
        _plain(stages, frames, counter)
    elif loop == "threaded":
        _threaded(stages, frames, counter)
    elif loop == "rails-process":
        if stages.rails is None:  # nothing to run beside: the same frames as the threaded loop
            _threaded(stages, frames, counter)
        elif not can_fork():
            error = FuzzyhError("the rails-process frame loop needs Linux (fork); use --loop threaded")
            raise StageFailure(stages.rails[0], error)
        else:
            _rails_process(stages, frames, counter)
    else:
        raise ValueError(f"unknown frame loop {loop!r}; loops: {', '.join(LOOPS)}")


def _plain(stages: RecordingStages, frames: Iterable[Frame], counter: FrameCounter) -> None:
    steps = _FrameSteps(stages)
    iterator = iter(frames)
    while True:
        try:
            frame = next(iterator)
        except StopIteration:
            return
        except Exception as exc:
            raise StageFailure(stages.reader, exc) from exc
        rails = steps.rails(frame)
        dets = steps.detect(frame, rails)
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

    def frames(self, q: queue.Queue) -> Iterable[Frame]:
        """The frames coming down ``q`` until its end; raises the failure that comes instead."""
        while True:
            item = self.get(q)
            if item is _END:
                return
            if isinstance(item, _Failed):
                raise item.error
            yield item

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
        while True:
            frame = lanes.get(to_detector)
            if frame is _END or isinstance(frame, _Failed):
                return
            rails = lanes.get(hints)  # this frame's
            if rails is _END:
                return
            try:
                dets: Any = steps.detect(frame, rails)
            except StageFailure as exc:
                lanes.put(detections, _Failed(exc))
                return
            if not lanes.put(detections, dets):
                return

    def finish(frame: Frame, rails: Rails | None) -> None:
        dets = lanes.get(detections)
        if isinstance(dets, _Failed):
            raise dets.error
        steps.write(steps.estimate(frame, dets, rails))
        counter.add(len(dets))

    # This thread finds the rails of frame i+1 while the detector works on frame i, with
    # frame i's rails; frame i is then estimated and written. A failure of the reader or
    # the finder on frame i+1 comes after frame i is written, as in the plain loop.
    previous_interval = sys.getswitchinterval()
    sys.setswitchinterval(min(previous_interval, THREADED_SWITCH_INTERVAL_S))
    pending: tuple[Frame, Rails | None] | None = None
    try:
        lanes.start("reader", read)
        lanes.start("detector", detect)
        incoming = iter(lanes.frames(to_main))
        while True:
            try:
                frame = next(incoming)
                rails = steps.rails(frame)
            except StopIteration:
                break
            except StageFailure:
                if pending is not None:
                    finish(*pending)
                raise
            lanes.put(hints, rails)
            if pending is not None:
                finish(*pending)
            pending = frame, rails
        if pending is not None:
            finish(*pending)
    finally:
        lanes.close()
        sys.setswitchinterval(previous_interval)


# --- the rails-process loop ----------------------------------------------------------------

_FINDER_ENDED = object()  # the reader could not send a frame: the finder's process has ended
_CHILD_EXIT_WAIT_S = 10.0  # for the finder's process to finish its frame in hand, send its counts and end
# The pitch meter runs in this process for the first frames; after PITCH_HANDOVER_FRAME of
# them it moves to the finder's when that makes the busier process lighter, judged on the CPU
# both took a frame from frame PITCH_MEASURED_FROM on (the first frames warm caches up).
PITCH_MEASURED_FROM = 8
PITCH_HANDOVER_FRAME = 40


def pitch_goes_to_finder(here_ms: float, finder_ms: float, pitch_ms: float) -> bool:
    """Whether moving the pitch meter (``pitch_ms`` of CPU a frame) from this process
    (``here_ms`` a frame, the meter included) to the finder's (``finder_ms``) makes the busier
    of the two lighter, which is what sets the frames per second."""
    return max(here_ms - pitch_ms, finder_ms + pitch_ms) < max(here_ms, finder_ms)


def _rails_process(stages: RecordingStages, frames: Iterable[Frame], counter: FrameCounter, depth: int = QUEUE_DEPTH) -> None:
    steps = _FrameSteps(stages)
    frames_in, frames_out = Pipe(duplex=False)
    rails_in, rails_out = Pipe(duplex=False)
    pitch_in, pitch_out = Pipe(duplex=False)  # the pitch meter, or None, once, at the handover
    hands_over = stages.pitch is not None and stages.rails is not None
    ring = _FrameRing(depth + 2)  # frames sent and not yet answered: those queued here, and two
    pid = os.fork()  # before any thread of this loop starts: the child has this thread only
    if pid == 0:
        status = 1
        try:
            frames_out.close()
            rails_in.close()
            pitch_out.close()
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the parent, which ends this
            _serve_rails(steps, ring, frames_in, rails_out, pitch_in if hands_over else None)
            status = 0
        finally:
            os._exit(status)  # no atexit handlers, no flushing of the parent's buffered files
    frames_in.close()
    rails_out.close()
    pitch_in.close()
    finder = _FinderProcess(pid, rails_in, stages)
    lanes = _Lanes()
    to_main = queue.Queue(depth)

    def read() -> None:  # owns frames_out: the only thread that sends frames or closes it
        item: Any = _END
        try:
            for frame in frames:
                if not ring.reserve(lanes.stop):  # a slot frees as the rails of a frame come back
                    return
                try:
                    frames_out.send(ring.put(frame))
                except OSError:  # the finder's process has ended, maybe between two frames
                    item = _FINDER_ENDED  # the main thread asks it why
                    return
                if not lanes.put(to_main, frame):
                    return
        except Exception as exc:
            item = _Failed(StageFailure(stages.reader, exc))
        finally:
            try:
                frames_out.send(None)  # no more frames
            except OSError:
                pass
            frames_out.close()
            lanes.put(to_main, item)  # returns at once when the main thread has stopped

    previous_interval = sys.getswitchinterval()
    sys.setswitchinterval(min(previous_interval, THREADED_SWITCH_INTERVAL_S))
    pitch_here = True  # the pitch meter runs in this process (until it is handed over)
    pitch_s = here_s = 0.0  # CPU since PITCH_MEASURED_FROM: the pitch meter's, this process's
    sent = 0  # frames done here
    try:
        lanes.start("reader", read)
        for frame in lanes.frames(to_main):
            if frame is _FINDER_ENDED:
                finder.rails()  # raises: how the process ended, or what it said last
                raise RuntimeError("the rail finder's process stopped taking frames")
            # This frame's rails; the finder goes on to the next frame's while this thread
            # measures the pitch (unless the finder has taken the meter over), detects,
            # estimates and writes.
            rails = finder.rails()  # a failure of the rails comes first, as in the plain loop
            ring.release()  # the finder has taken that frame out of its slot
            if pitch_here:
                started = time.thread_time()
                steps.pitch(frame, rails)
                pitch_s += time.thread_time() - started
            dets = steps.detect(frame, rails)
            steps.write(steps.estimate(frame, dets, rails))
            counter.add(len(dets))
            sent += 1
            if hands_over and sent == PITCH_MEASURED_FROM:
                pitch_s, here_s = 0.0, time.process_time()
                finder.cpu_from = finder.cpu_s
            elif hands_over and sent == PITCH_HANDOVER_FRAME:
                ms = 1000 / (PITCH_HANDOVER_FRAME - PITCH_MEASURED_FROM)  # a frame, of seconds over them all
                here_ms, finder_ms = ms * (time.process_time() - here_s), ms * (finder.cpu_s - finder.cpu_from)
                pitch_here = not pitch_goes_to_finder(here_ms, finder_ms, ms * pitch_s)
                _send_or_lose(pitch_out, None if pitch_here else stages.pitch)  # its state after this frame
    finally:
        lanes.stop.set()
        pitch_out.close()  # a finder waiting for the pitch meter stops
        finder.close()
        lanes.close()
        ring.close()
        sys.setswitchinterval(previous_interval)


def _send_or_lose(conn: Connection, message: Any) -> None:
    """Sends unless the other end has gone (its rails say why, the next time they are asked)."""
    try:
        conn.send(message)
    except OSError:
        pass


def _serve_rails(
    steps: _FrameSteps, ring: "_FrameRing", frames_in: Connection, rails_out: Connection, pitch_in: Connection | None
) -> None:
    """The finder's process: the rails of every frame sent, in order, with this process's CPU
    time so far, until the end or a failure; then what the finder counted. With ``pitch_in``,
    the parent's pitch meter (its state after frame PITCH_HANDOVER_FRAME - 1) or None comes
    from there before the rails of that frame go back; given, it measures the pitch here on."""
    pitch = None
    done = 0
    try:
        while True:
            try:
                sent = frames_in.recv()
            except EOFError:  # the parent has stopped
                break
            if sent is None:
                break
            frame = ring.take(sent)
            try:
                rails = steps.find_rails(frame)
                if pitch_in is not None and done == PITCH_HANDOVER_FRAME:
                    pitch = pitch_in.recv()  # EOFError: the parent has stopped
                if pitch is not None:
                    steps.measure_pitch(pitch, frame, rails)
            except StageFailure as failure:
                rails_out.send(("failed", failure.stage is MOTION_STAGE, _portable(failure.error)))
                break
            except EOFError:
                break
            rails_out.send(("rails", rails, time.process_time()))
            done += 1
    finally:
        try:
            rails_out.send(("counts", read_counts(steps._rails[1]), None if pitch is None else pitch.counts))
        except OSError:
            pass


@dataclass(frozen=True)
class _InSlot:
    """Where an array of a frame lies in the ring's shared memory."""

    offset: int
    shape: tuple[int, ...]
    dtype: str


@dataclass(frozen=True)
class _SharedFrame:
    """A frame on its way to the finder: its arrays (``image``, ``raw``: an :class:`_InSlot`
    or None) in a slot of the ring, the rest of it pickled with this."""

    frame: Frame


class _FrameRing:
    """Frames' pixels from this process to the finder's through memory both share (mapped
    before the fork), ``slots`` frames at most in flight: pickling a frame whole through a
    pipe cost both processes 0.4-0.7 ms of CPU a frame (copies, and a pipe holds 64 KiB: a
    context switch per piece), a copy into a slot and out of it about 0.03 ms. The finder
    copies each frame out of its slot at once, so it owns its arrays as it did when they came
    pickled; a slot is reserved by the reader thread before it writes a frame there and
    released by the main thread when that frame's rails have come back (frames are answered in
    the order sent, so slots are used and freed in turn). A frame whose arrays do not fit in a
    slot, or are not plain C-contiguous arrays, goes through the pipe whole, as before."""

    SLOT_BYTES = 16 * 2**20  # address space only: pages are memory once a frame touches them

    def __init__(self, slots: int):
        self.slots = slots
        self._memory = mmap.mmap(-1, slots * self.SLOT_BYTES)  # anonymous and MAP_SHARED: the child shares it
        self._free = threading.Semaphore(slots)
        self._next = 0

    def reserve(self, stop: threading.Event) -> bool:
        """Waits for a free slot (the next in turn); False when ``stop`` is set first."""
        while not stop.is_set():
            if self._free.acquire(timeout=0.1):
                return True
        return False

    def release(self) -> None:
        self._free.release()

    def put(self, frame: Frame) -> Frame | _SharedFrame:
        """``frame`` into the slot reserved last: what to send the finder for it."""
        offset = (self._next % self.slots) * self.SLOT_BYTES
        self._next += 1
        arrays = [a for a in (frame.image, frame.raw) if a is not None]
        if not all(type(a) is np.ndarray and a.flags.c_contiguous and not a.dtype.hasobject for a in arrays):
            return frame
        if sum(_aligned(a.nbytes) for a in arrays) > self.SLOT_BYTES:
            return frame
        placed = []
        for array in (frame.image, frame.raw):
            if array is None:
                placed.append(None)
                continue
            self._view(offset, array.shape, array.dtype)[...] = array
            placed.append(_InSlot(offset, array.shape, array.dtype.str))
            offset += _aligned(array.nbytes)
        image, raw = placed
        return _SharedFrame(Frame(frame.recording, frame.index, frame.timestamp_ns, image, raw, frame.source_name))

    def take(self, sent: Frame | _SharedFrame) -> Frame:
        """The frame that :meth:`put` sent, its arrays copied out of the slot (in the finder)."""
        if not isinstance(sent, _SharedFrame):
            return sent
        frame = sent.frame
        frame.image = self._copy(frame.image)
        frame.raw = self._copy(frame.raw)
        return frame

    def _copy(self, where: _InSlot | None) -> np.ndarray | None:
        return None if where is None else self._view(where.offset, where.shape, np.dtype(where.dtype)).copy()

    def _view(self, offset: int, shape: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
        count = math.prod(shape)
        return np.frombuffer(self._memory, dtype=dtype, count=count, offset=offset).reshape(shape)

    def close(self) -> None:
        try:
            self._memory.close()
        except BufferError:  # a view of it still alive (in a traceback): unmapped when that goes
            pass


def _aligned(nbytes: int) -> int:
    return -(-nbytes // 64) * 64


def _portable(error: BaseException) -> BaseException:
    """``error`` as it can cross to the parent: itself if it pickles (with the child's
    traceback as a note), else a FuzzyhError that keeps its type's name and message."""
    text = "".join(traceback.format_exception(error, limit=8))
    try:
        pickle.loads(pickle.dumps(error))
        portable = error
    except Exception:
        portable = FuzzyhError(f"{type(error).__name__}: {error}")
    portable.add_note(f"in the rail finder's process:\n{text}")
    return portable


class _FinderProcess:
    """The parent's end of the finder's process: each frame's rails in order, its counts at
    the end, and no process left behind."""

    def __init__(self, pid: int, conn: Connection, stages: RecordingStages):
        self.pid: int | None = pid
        self.conn = conn
        self.stages = stages
        self.cpu_s = self.cpu_from = 0.0  # the process's CPU time at the last rails, and at a mark

    def rails(self) -> Rails | None:
        try:
            message = self.conn.recv()
        except (EOFError, OSError):
            error = RuntimeError(f"the rail finder's process ended without a result ({self._reap(grace_s=1.0)})")
            raise StageFailure(self.stages.rails[0], error) from None
        if message[0] == "rails":
            self.cpu_s = message[2]
            return message[1]
        if message[0] == "failed":
            raise StageFailure(MOTION_STAGE if message[1] else self.stages.rails[0], message[2])
        raise RuntimeError(f"unexpected message from the rail finder's process: {message[0]!r}")

    def close(self) -> None:
        """Takes the finder's counts (its process sends them once its frames end, after rails
        nobody waits for any more), then reaps the process, killing it if it hangs."""
        deadline = time.monotonic() + _CHILD_EXIT_WAIT_S
        while self.pid is not None:
            left = deadline - time.monotonic()
            try:
                if left <= 0 or not self.conn.poll(left):
                    break
                message = self.conn.recv()
            except (EOFError, OSError):
                break
            if message[0] == "counts":
                self._adopt_counts(*message[1:])
                break
        if self.pid is not None:
            self._reap(grace_s=1.0)
        self.conn.close()

    def _adopt_counts(self, finder_counts: dict | None, pitch_counts: Counter | None) -> None:
        if finder_counts is not None:
            self.stages.counted_elsewhere[id(self.stages.rails[1])] = finder_counts
        if pitch_counts is not None:  # the meter's tally from where it ran last: every frame's
            self.stages.pitch.counts = pitch_counts

    def _reap(self, grace_s: float) -> str:
        """Waits up to ``grace_s`` for the process to end, then kills it; how it ended."""
        assert self.pid is not None
        deadline = time.monotonic() + grace_s
        done, status = os.waitpid(self.pid, os.WNOHANG)
        while not done and time.monotonic() < deadline:
            time.sleep(0.005)
            done, status = os.waitpid(self.pid, os.WNOHANG)
        if not done:
            os.kill(self.pid, signal.SIGKILL)
            done, status = os.waitpid(self.pid, 0)
        self.pid = None
        if os.WIFSIGNALED(status):
            return f"killed by signal {os.WTERMSIG(status)}"
        return f"exit status {os.WEXITSTATUS(status)}"
