"""The column table of labelled boxes that every format is read into."""

from __future__ import annotations

import re
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np

from fuzzyh_batch.errors import FuzzyhError

NS_PER_S = 1_000_000_000
_TRAILING_NUMBER = re.compile(r"(\d+)$")


class LabelsError(FuzzyhError):
    """A labels or detections file cannot be used (one line naming the file and the key)."""


@dataclass
class BoxTable:
    """Boxes of a labels file as columns, N rows. Boxes are xyxy in frame pixels with pixel
    centres at integers (this project's convention). ``object`` is an integer id per object
    (-1 when the file has none). A frame key column is None when the file does not have it:
    ``frame`` (the frame number), ``timestamp_ns``, ``name`` (the frame's image file name),
    ``recording`` (the recording id, for files holding several recordings)."""

    source: Path
    xyxy: np.ndarray
    score: np.ndarray
    label: np.ndarray
    object: np.ndarray
    frame: np.ndarray | None = None
    timestamp_ns: np.ndarray | None = None
    name: np.ndarray | None = None
    recording: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.xyxy)

    def take(self, index) -> "BoxTable":
        def pick(column):
            return None if column is None else column[index]

        return BoxTable(
            self.source, self.xyxy[index], self.score[index], self.label[index], self.object[index],
            pick(self.frame), pick(self.timestamp_ns), pick(self.name), pick(self.recording),
        )  # fmt: skip

    @property
    def recordings(self) -> list[str]:
        return [] if self.recording is None else sorted(set(self.recording.tolist()))


def seconds_to_ns(text) -> int:
    """Seconds (a decimal string, a Decimal or a number) as integer nanoseconds, exactly for
    decimal text (a float would round a Unix time to a quarter of a microsecond)."""
    try:
        value = text if isinstance(text, Decimal) else Decimal(str(text).strip())
        return int((value * NS_PER_S).to_integral_value())
    except (InvalidOperation, ValueError):
        raise ValueError(f"{text!r} is not a number of seconds") from None


def object_ids(names) -> np.ndarray:
    """Integer ids for object names: the number a name ends with (``person0002`` -> 2, ``7`` ->
    7) when those numbers tell the names apart, else the position in sorted name order."""
    names = [str(n) for n in names]
    unique = sorted(set(names))
    numbers = {}
    for n in unique:
        m = _TRAILING_NUMBER.search(n)
        numbers[n] = int(m.group(1)) if m else None
    if all(v is not None for v in numbers.values()) and len(set(numbers.values())) == len(unique):
        lookup = numbers
    else:
        lookup = {n: i for i, n in enumerate(unique)}
    return np.array([lookup[n] for n in names], dtype=np.int64)


def check_boxes(xyxy: np.ndarray, where: str, row_labels) -> None:
    """Finite boxes with x1 < x2 and y1 < y2; the first bad one is an error naming its row."""
    finite = np.isfinite(xyxy).all(axis=1)
    ordered = (xyxy[:, 2] > xyxy[:, 0]) & (xyxy[:, 3] > xyxy[:, 1])
    bad = np.flatnonzero(~(finite & ordered))
    if len(bad):
        i = bad[0]
        what = "not finite numbers" if not finite[i] else "need x1 < x2 and y1 < y2 (an empty or swapped box)"
        raise LabelsError(f"{where}: {row_labels[i]}: box {np.round(xyxy[i], 3).tolist()}: {what}")
