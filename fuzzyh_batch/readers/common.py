"""What every reader shares: the frame range parameters, the normalisation field and a
FrameSource base that counts skipped frames and marks damaged recordings partial.

Frame selection is the same for all readers and counts frames of the SOURCE: ``start`` is
the first source frame index read (0-based), ``stop`` the index to stop before (exclusive),
``stride`` keeps every n-th frame from ``start`` (``start``, ``start + stride``, ...).
``Frame.index`` is the source frame index, so results refer to the recording's own numbering
whatever the selection. A frame that is selected but unreadable is skipped (counted by reason)
and keeps its place in the numbering.
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from collections import Counter
from pathlib import Path
from typing import Iterator

from pydantic import Field, model_validator

from fuzzyh_batch.params import StageParams
from fuzzyh_batch.readers.normalize import NormalizeParams, Normalizer, normalize_field
from fuzzyh_batch.types import Frame


class FrameRangeParams(StageParams):
    """Parameters every reader has: which frames to read and how to normalise them."""

    start: int = Field(0, ge=0, description="first source frame to read (0-based frame index)")
    stop: int | None = Field(
        None, ge=0, description="source frame index to stop before (exclusive); null: to the end"
    )
    stride: int = Field(1, ge=1, description="keep every n-th frame from start (1: every frame)")
    normalize: NormalizeParams | None = normalize_field()

    @model_validator(mode="after")
    def _check_range(self):
        if self.stop is not None and self.stop <= self.start:
            raise ValueError(f"stop ({self.stop}) must be greater than start ({self.start})")
        return self

    def selects(self, index: int) -> bool:
        """Whether source frame ``index`` is read (ignoring ``stop``: see :meth:`done`)."""
        return index >= self.start and (index - self.start) % self.stride == 0

    def done(self, index: int) -> bool:
        """Whether source frame ``index`` and all after it are past ``stop``."""
        return self.stop is not None and index >= self.stop

    def count(self, total: int) -> int:
        """How many of ``total`` source frames the range selects."""
        end = total if self.stop is None else min(total, self.stop)
        return max(0, (end - self.start + self.stride - 1) // self.stride)


class FrameSourceBase(ABC):
    """An opened recording: iterate for frames; ``skipped`` counts frames left out by
    reason, ``partial`` says why the recording ended early (None when it did not).

    Subclasses implement :meth:`_frames` (yielding frames before normalisation) and may
    override :meth:`_close` and :attr:`frame_count`.
    """

    def __init__(self, recording: str, params: FrameRangeParams):
        self.recording = recording
        self.params = params
        self.skipped: Counter = Counter()
        self.partial: str | None = None
        self._normalizer = Normalizer(params.normalize) if params.normalize is not None else None
        self._closed = False

    @property
    def frame_count(self) -> int | None:
        return None

    def __iter__(self) -> Iterator[Frame]:
        if self._normalizer is None:
            yield from self._frames()
            return
        normalise = self._normalizer.frame
        for frame in self._frames():
            yield normalise(frame)

    @abstractmethod
    def _frames(self) -> Iterator[Frame]:
        """The recording's frames, before normalisation."""

    def skip(self, reason: str) -> None:
        self.skipped[reason] += 1

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._close()

    def _close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_DIGITS = re.compile(r"(\d+)")


def natural_key(path: Path | str) -> tuple:
    """Sort key putting frame2 before frame10 (numbers compared as numbers)."""
    name = path.name if isinstance(path, Path) else str(path)
    return tuple(int(part) if part.isdigit() else part.lower() for part in _DIGITS.split(name))


GLOB_CHARS = "*?["


def is_glob(path: Path | str) -> bool:
    return any(c in str(path) for c in GLOB_CHARS)


def recording_id(path: Path) -> str:
    """The id of a recording: its file name without suffix, its folder name, or for a glob
    (``runs/night1/*.png``) the name of its last folder before the pattern."""
    path = Path(path)
    if is_glob(path) and not path.exists():
        root = next((d for d in path.parents if not is_glob(d)), Path("."))
        return root.name or Path.cwd().name
    return path.name if path.is_dir() or not path.suffix else path.stem
