"""What each kind of stage must provide: the protocols the runner calls.

A factory registered through a hook (see :mod:`fuzzyh_batch.hookspecs`) returns an object with
these methods. The runner builds fresh stage instances for every recording, so a stage may keep
state (a tracker, the last rails found) in plain attributes.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Iterator, Mapping, Protocol, runtime_checkable

import numpy as np

from fuzzyh_batch.types import Detections, DistanceEstimates, Frame, FrameResult, Rails, RecordingInfo, Tracks


class FrameSource(Protocol):
    """One opened recording. Iterating yields frames one at a time (never the whole recording
    in memory). ``skipped`` counts frames left out, by reason; ``partial`` is a reason string
    when the recording ended early because of damage (frames before it were yielded)."""

    skipped: Counter
    partial: str | None

    def __iter__(self) -> Iterator[Frame]: ...

    def close(self) -> None: ...

    @property
    def frame_count(self) -> int | None:
        """How many frames iteration will yield, if known cheaply (for progress bars)."""


@runtime_checkable
class Reader(Protocol):
    def recordings(self, path: Path) -> list[Path]:
        """The recordings found at an input path (a file, or a folder to look into)."""

    def open(self, path: Path) -> FrameSource:
        """Open one recording; raise :class:`fuzzyh_batch.errors.RecordingError` if impossible."""


@runtime_checkable
class Detector(Protocol):
    def detect(self, frame: Frame, rails_hint: Rails | None) -> Detections:
        """Objects in the frame. ``rails_hint`` is the frame's rails (with the camera's pitch
        offset when it is measured), else the last frame's that had any; None before any."""


@runtime_checkable
class RailFinder(Protocol):
    def find(self, frame: Frame) -> Rails | None:
        """Both rails in the frame, or None when they are not found."""


@runtime_checkable
class Estimator(Protocol):
    def estimate(self, frame: Frame, detections: Detections, rails: Rails | None) -> DistanceEstimates:
        """A distance (or NaN and a reason) for every detection, in order. The runner sets the
        estimator's pipeline name on the result."""


@runtime_checkable
class Tracker(Protocol):
    """Follows objects through one recording (the runner builds a fresh tracker per recording).

    ``update`` sees every frame's result (detections, rails, every estimator's distances) after
    the estimators and before the writers, and gives each detection its confirmed track id (-1
    for none, e.g. while a track is not yet confirmed); the runner puts them in
    ``result.detections.track_id``. ``finish`` is called once after the last frame of a
    recording that succeeded (or ended early but usable) and gives every confirmed track with
    its smoothed distances; the runner hands them to each writer's ``finish``."""

    def open(self, recording: RecordingInfo) -> None: ...

    def update(self, result: FrameResult) -> np.ndarray: ...

    def finish(self) -> Tracks: ...


class OutputFiles(Protocol):
    """Where writers put files. ``path(name)`` gives a temporary path for the final file
    ``<output>/<name>``; the runner renames it when the recording completes and removes it
    if the recording fails."""

    directory: Path

    def path(self, name: str) -> Path: ...


@runtime_checkable
class Writer(Protocol):
    def open(self, recording: RecordingInfo, outputs: OutputFiles) -> None: ...

    def write(self, result: FrameResult) -> None: ...

    # Optional: ``finish(tracks: Tracks) -> None``, called after the last ``write`` and before
    # ``close`` when the pipeline has a tracker: every confirmed track of the recording with
    # its smoothed distances, known only once the whole recording has been seen.

    def close(self) -> None:
        """Finish the files (flush, write footers). Called only when the recording succeeded
        or is partial; on failure the runner calls ``abort`` if the writer has it."""


@runtime_checkable
class Counting(Protocol):
    """Optional, for a stage of any kind: what it counted over the recording so far, by event
    name (e.g. ``{"gauge_from_marks": 12}``). The runner calls it once when the recording is
    done (or has failed) and writes the result to the recording's manifest entry, under
    ``counts.<kind>.<stage name>``."""

    def counts(self) -> Mapping[str, int]: ...


def read_counts(stage: object) -> dict[str, int] | None:
    """A stage's :class:`Counting` ``counts()`` as ``{event: count}``; None for a stage without
    one, or whose ``counts()`` fails or gives no mapping of names to numbers: counting is a
    report on the recording, never a reason to fail it."""
    counts = getattr(stage, "counts", None)
    if not callable(counts):
        return None
    try:
        return {str(k): int(v) for k, v in dict(counts()).items()}
    except Exception:  # a broken counter: see the docstring
        return None
