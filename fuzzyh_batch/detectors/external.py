"""The ``boxes`` detector: detections from outside, read from a file, not found in the pixels.

To score the estimators without detector noise (feed them the ground truth's boxes) or to use
any other detector's output. Formats (``format: auto`` tells them apart):

* **CSV** with ``x1, y1, x2, y2`` and ``frame`` or ``timestamp_s``; optional ``recording``,
  ``label``, ``score``, ``object``: this project's results CSV and the scenario generator's
  ``truth.csv`` are such files.
* **COCO JSON** (``images``, ``annotations``, ``categories``): boxes by image file name, or by
  frame number for frames without a file (a video's, a bag's).
* **OpenLABEL JSON** (OSDaR23): the 2D boxes of one camera ``stream``, by the stream's image
  file name, else frame number.

Each frame takes the boxes whose key matches it (``match``): its image file name (``name``),
its frame index (``frame``) or its timestamp (``timestamp``: the nearest within ``tolerance_s``).
A file with a ``recording`` column holds several recordings: a frame takes the rows of its own
recording (or of the one ``recording`` names). The file is read once per process.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, ValidationInfo, model_validator

from fuzzyh_batch.errors import StageError
from fuzzyh_batch.labels import BoxTable, LabelsError, load_boxes
from fuzzyh_batch.params import InputPath, StageParams
from fuzzyh_batch.types import Detections, Frame, Rails

MatchKey = Literal["auto", "name", "frame", "timestamp"]


class BoxesParams(StageParams):
    path: InputPath = Field(description="file of boxes: CSV, COCO JSON or OpenLABEL JSON, relative to the pipeline file")
    format: Literal["auto", "csv", "coco", "openlabel"] = Field(
        "auto", description="file format; auto: .csv is CSV, a JSON file with 'openlabel' is OpenLABEL, with 'images' COCO"
    )
    stream: str | None = Field(None, description="OpenLABEL: the camera stream whose 2D boxes to take, e.g. ir_center (default: the only one)")
    match: MatchKey = Field(
        "auto",
        description="how a frame finds its boxes: name (image file name), frame (index), timestamp; "
        "auto: name where both the frame and the file have names, else frame where the file has frame numbers, else timestamp",
    )
    tolerance_s: float = Field(0.001, ge=0, description="match: timestamp: largest time difference of a box to its frame, seconds")
    recording: str | None = Field(
        None, description="for a file with a recording column: take the rows of this recording id (default: the recording being processed)"
    )
    labels: list[str] | None = Field(None, description="keep only boxes of these labels (default: all)")
    rename: dict[str, str] = Field(default_factory=dict, description="label written for a label of the file, e.g. {pedestrian: person}")
    default_label: str = Field("person", description="label of boxes whose file gives none (a truth.csv)")
    min_score: float = Field(0.0, ge=0, description="drop boxes scored below this")

    @model_validator(mode="after")
    def _readable(self, info: ValidationInfo):
        """Read the file now, so that `validate` reports a broken one before any frame."""
        if (info.context or {}).get("check_files", True) is not False:
            try:
                self.table()
            except LabelsError as exc:
                raise ValueError(str(exc)) from None
        return self

    def table(self) -> BoxTable:
        """The file's boxes, kept labels only, renamed (cached)."""
        table = load_boxes(self.path, self.format, stream=self.stream, default_label=self.default_label)
        keep = table.score >= self.min_score
        if self.labels is not None:
            keep &= np.isin(table.label.astype(str), self.labels)
            if len(table) and not keep.any():
                have = ", ".join(sorted(set(table.label.astype(str).tolist())))
                raise LabelsError(f"{table.source}: labels {self.labels}: no box of these labels; the file has: {have}")
        table = table.take(np.flatnonzero(keep))  # a copy: the cached table is shared
        if self.rename:
            table.label = np.array([self.rename.get(str(x), x) for x in table.label], dtype=object)
        return table


class BoxesDetector:
    """Boxes of a file for each frame (see the module docstring)."""

    def __init__(self, params: BoxesParams):
        self.params = params
        self.table = params.table()
        self._recording: str | None = None
        self._rows: BoxTable | None = None
        self._index: dict = {}
        self._times: np.ndarray | None = None
        self._keys: str | None = None

    def _select_recording(self, recording: str) -> None:
        table, want = self.table, self.params.recording or recording
        if table.recording is not None:
            rows = np.flatnonzero(table.recording == want)
            if not len(rows):
                raise StageError(
                    f"{table.source}: no boxes of recording {want!r}; the file has recordings: {', '.join(table.recordings)}"
                    " (set recording: to take one of them)"
                )
            table = table.take(rows)
        self._recording, self._rows, self._index, self._times, self._keys = recording, table, {}, None, None

    def _key_kind(self, frame: Frame) -> str:
        rows, wanted = self._rows, self.params.match
        available = {"name": rows.name is not None, "frame": rows.frame is not None, "timestamp": rows.timestamp_ns is not None}
        if wanted == "auto":
            if available["name"] and frame.source_name is not None:
                return "name"
            wanted = "frame" if available["frame"] else "timestamp"
        if not available[wanted]:
            have = ", ".join(k for k, ok in available.items() if ok) or "none"
            raise StageError(f"{rows.source}: match: {wanted}: the file has no {wanted} for its boxes (it has: {have})")
        if wanted == "name" and frame.source_name is None:
            raise StageError(f"{rows.source}: match: name: the frames of this reader have no file names; match by frame or timestamp")
        return wanted

    def _lookup(self, frame: Frame) -> np.ndarray:
        kind = self._keys
        if kind == "timestamp":
            if self._times is None:
                order = np.argsort(self._rows.timestamp_ns, kind="stable")
                self._times = self._rows.timestamp_ns[order]
                self._index = {}
                for i in order:
                    self._index.setdefault(int(self._rows.timestamp_ns[i]), []).append(i)
            times = self._times
            if not len(times):
                return np.zeros(0, dtype=np.int64)
            k = int(np.searchsorted(times, frame.timestamp_ns))
            near = [times[j] for j in (k - 1, k) if 0 <= j < len(times)]
            best = min(near, key=lambda t: abs(int(t) - frame.timestamp_ns))
            if abs(int(best) - frame.timestamp_ns) > self.params.tolerance_s * 1e9:
                return np.zeros(0, dtype=np.int64)
            return np.asarray(self._index[int(best)], dtype=np.int64)
        if not self._index:
            column = self._rows.name if kind == "name" else self._rows.frame
            for i, key in enumerate(column.tolist()):
                self._index.setdefault(key, []).append(i)
        key = frame.source_name if kind == "name" else frame.index
        return np.asarray(self._index.get(key, ()), dtype=np.int64)

    def detect(self, frame: Frame, rails_hint: Rails | None) -> Detections:
        if frame.recording != self._recording or self._rows is None:
            self._select_recording(frame.recording)
        if self._keys is None:
            self._keys = self._key_kind(frame)
        rows = self._lookup(frame)
        t = self._rows
        return Detections(t.xyxy[rows], t.score[rows], t.label[rows], t.object[rows])
