"""The `csv` writer: one row per detected object per frame, every estimator side by side.

``pitch_offset_px`` is the frame's pitch offset (the same on every row of a frame; empty when
unknown): how far the picture had moved against the calibration, which the estimators with
``compensate: rails`` took off the foot rows."""

from __future__ import annotations

import csv
import math

from pydantic import Field

from fuzzyh_batch.params import StageParams
from fuzzyh_batch.stages import OutputFiles
from fuzzyh_batch.types import FrameResult, RecordingInfo

BASE_COLUMNS = (
    "recording", "frame", "timestamp_s", "object", "label", "score",
    "x1", "y1", "x2", "y2", "foot_u", "foot_v", "on_track", "pitch_offset_px",
)  # fmt: skip


def csv_columns(estimator_names) -> list[str]:
    """The header of a results CSV for the given estimators, in pipeline order."""
    return list(BASE_COLUMNS) + [f"distance_{name}" for name in estimator_names]


def format_timestamp(ns: int) -> str:
    """Seconds with nine decimals, exact (no float rounding of nanoseconds)."""
    sign = "-" if ns < 0 else ""
    ns = abs(int(ns))
    return f"{sign}{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


class CsvParams(StageParams):
    decimals: int = Field(3, ge=0, le=9, description="decimals of pixel coordinates and distances (metres)")
    delimiter: str = Field(",", min_length=1, max_length=1, description="field separator, one character")


class CsvWriter:
    def __init__(self, params: CsvParams):
        self.params = params
        self._file = None

    def open(self, recording: RecordingInfo, outputs: OutputFiles) -> None:
        self._file = open(outputs.path(f"{recording.id}.csv"), "w", newline="", encoding="utf-8")
        self._csv = csv.writer(self._file, delimiter=self.params.delimiter, lineterminator="\n")
        self._csv.writerow(csv_columns(recording.estimator_names))
        self._names = list(recording.estimator_names)
        self._recording = recording.id  # as the file and the manifest name it

    def write(self, result: FrameResult) -> None:
        dets = result.detections
        n = len(dets)
        if n == 0:
            return
        d = self.params.decimals
        frame = result.frame
        ts = format_timestamp(frame.timestamp_ns)
        xyxy = dets.xyxy.round(d).tolist()
        foot = dets.foot_points.round(d).tolist()
        scores = dets.score.round(4).tolist()
        track = dets.track_id.tolist()
        on_track = None if result.on_track is None else result.on_track.tolist()
        pitch = None if result.rails is None else result.rails.pitch_offset_px
        pitch = "" if pitch is None else round(float(pitch), d)
        distances = [result.estimates[name].metres.round(d).tolist() for name in self._names]
        rows = []
        for i in range(n):
            row = [
                self._recording, frame.index, ts, track[i] if track[i] >= 0 else i, dets.label[i], scores[i],
                *xyxy[i], *foot[i], "" if on_track is None else int(on_track[i]), pitch,
            ]  # fmt: skip
            row.extend("" if math.isnan(col[i]) else col[i] for col in distances)
            rows.append(row)
        self._csv.writerows(rows)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    abort = close
