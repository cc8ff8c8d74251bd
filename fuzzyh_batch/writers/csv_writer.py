"""The `csv` writer: one row per detected object per frame, every estimator side by side.

``pitch_offset_px`` is the frame's pitch offset (the same on every row of a frame; empty when
unknown): how far the picture had moved against the calibration, which the estimators with
``compensate: rails`` took off the foot rows.

With a tracker, each row also names its track, and each estimator gets a ``smoothed_<name>``
column; both are known only at the end of the recording. The rows are written to the partial
file as the frames come (nothing is held in memory) and, at ``finish``, read back once and
written again with the track ids (also of the hits a track had before it was confirmed) and the
smoothed distances filled in, chunk by chunk; ``<recording>.tracks.csv`` gets one row per track.
"""

from __future__ import annotations

import csv
import math
import os
from itertools import islice
from pathlib import Path

import numpy as np

from pydantic import Field

from fuzzyh_batch.params import StageParams
from fuzzyh_batch.stages import OutputFiles
from fuzzyh_batch.types import FrameResult, RecordingInfo, Tracks

BASE_COLUMNS = (
    "recording", "frame", "timestamp_s", "object", "label", "score",
    "x1", "y1", "x2", "y2", "foot_u", "foot_v", "on_track", "pitch_offset_px",
)  # fmt: skip
TRACK_COLUMN = "track"
DISTANCE_PREFIX = "distance_"
SMOOTHED_PREFIX = "smoothed_"
TRACKS_SUFFIX = ".tracks.csv"
REWRITE_CHUNK_ROWS = 65536


def csv_columns(estimator_names, tracked: bool = False) -> list[str]:
    """The header of a results CSV for the given estimators, in pipeline order; ``tracked``
    (the pipeline has a tracker) adds ``track`` after ``object`` and ``smoothed_<name>``
    after the distances."""
    base = list(BASE_COLUMNS)
    if tracked:
        base.insert(base.index("object") + 1, TRACK_COLUMN)
    out = base + [f"{DISTANCE_PREFIX}{name}" for name in estimator_names]
    if tracked:
        out += [f"{SMOOTHED_PREFIX}{name}" for name in estimator_names]
    return out


def tracks_columns(estimator_names) -> list[str]:
    """The header of ``<recording>.tracks.csv``."""
    out = ["track", "label", "first_frame", "first_time_s", "last_frame", "last_time_s", "frames", "on_track_frames"]
    for name in estimator_names:
        out += [f"first_{name}", f"min_{name}"]
    return out + ["closing_speed_mps", "time_to_reach_s"]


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
        self._path = outputs.path(f"{recording.id}.csv")
        self._outputs = outputs
        self._tracked = recording.tracker is not None
        self._file = open(self._path, "w", newline="", encoding="utf-8")
        self._csv = csv.writer(self._file, delimiter=self.params.delimiter, lineterminator="\n")
        self._csv.writerow(csv_columns(recording.estimator_names, self._tracked))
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
        tracked = self._tracked
        smoothed_later = [""] * len(self._names)  # filled in by finish()
        for i in range(n):
            # with a tracker, `object` is the index in the frame and `track` the identity
            ident = [i, track[i] if track[i] >= 0 else ""] if tracked else [track[i] if track[i] >= 0 else i]
            row = [
                self._recording, frame.index, ts, *ident, dets.label[i], scores[i],
                *xyxy[i], *foot[i], "" if on_track is None else int(on_track[i]), pitch,
            ]  # fmt: skip
            row.extend("" if math.isnan(col[i]) else col[i] for col in distances)
            if tracked:
                row.extend(smoothed_later)
            rows.append(row)
        self._csv.writerows(rows)

    def finish(self, tracks: Tracks) -> None:
        """Fill in every row's track id and smoothed distances (one pass over the written rows,
        a chunk at a time) and write ``<recording>.tracks.csv``."""
        if self._file is None:
            return
        self._file.close()
        self._file = None
        self._rewrite(tracks)
        self._write_tracks(tracks)

    def _rewrite(self, tracks: Tracks) -> None:
        delimiter, d = self.params.delimiter, self.params.decimals
        temporary = Path(f"{self._path}.rewrite")
        with open(self._path, newline="", encoding="utf-8") as src, open(temporary, "w", newline="", encoding="utf-8") as dst:
            reader = csv.reader(src, delimiter=delimiter)
            writer = csv.writer(dst, delimiter=delimiter, lineterminator="\n")
            header = next(reader)
            writer.writerow(header)
            at_frame, at_object, at_track = header.index("frame"), header.index("object"), header.index(TRACK_COLUMN)
            at_smoothed = [header.index(f"{SMOOTHED_PREFIX}{name}") for name in self._names]
            while True:
                rows = list(islice(reader, REWRITE_CHUNK_ROWS))
                if not rows:
                    break
                frames = np.fromiter((int(r[at_frame]) for r in rows), dtype=np.int64, count=len(rows))
                objects = np.fromiter((int(r[at_object]) for r in rows), dtype=np.int64, count=len(rows))
                ids, smoothed = tracks.lookup(frames, objects)
                ids = ids.tolist()
                columns = [smoothed[name].round(d).tolist() for name in self._names]
                for k, row in enumerate(rows):
                    row[at_track] = ids[k] if ids[k] >= 0 else ""
                    for at, col in zip(at_smoothed, columns):
                        row[at] = "" if math.isnan(col[k]) else col[k]
                writer.writerows(rows)
        os.replace(temporary, self._path)

    def _write_tracks(self, tracks: Tracks) -> None:
        d = self.params.decimals
        path = self._outputs.path(f"{self._recording}{TRACKS_SUFFIX}")
        with open(path, "w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f, delimiter=self.params.delimiter, lineterminator="\n")
            header = tracks_columns(self._names)
            writer.writerow(header)
            for track in tracks:
                row = track.summary(self._names, tracks.closing_from)
                row["first_time_s"] = format_timestamp(int(track.timestamp_ns[0]))
                row["last_time_s"] = format_timestamp(int(track.timestamp_ns[-1]))
                writer.writerow([_cell(row[h], d) for h in header])

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    abort = close


def _cell(value, decimals: int):
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if not math.isfinite(value) else round(value, decimals)
    return value
