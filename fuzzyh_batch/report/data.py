"""Reading a run's results (the csv writer's files and ``manifest.json``) and a truth file,
as column arrays."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fuzzyh_batch.errors import FuzzyhError
from fuzzyh_batch.labels.csvfile import read_csv_columns
from fuzzyh_batch.writers.csv_writer import BASE_COLUMNS
from fuzzyh_batch.writers.csv_writer import SMOOTHED_PREFIX, TRACK_COLUMN, TRACKS_SUFFIX, tracks_columns

# what a results CSV must have (pitch_offset_px came later: older runs lack it)
RESULT_COLUMNS = tuple(c for c in BASE_COLUMNS if c != "pitch_offset_px")

TRUTH_COLUMNS = (
    "recording", "frame", "timestamp_s", "object", "distance_m", "lateral_m",
    "x1", "y1", "x2", "y2", "foot_u", "foot_v",
)  # fmt: skip
DISTANCE_PREFIX = "distance_"
TRACKS_COLUMNS = tuple(tracks_columns([]))  # of <recording>.tracks.csv, beside <recording>.csv; then first_/min_<name>
MANIFEST_NAME = "manifest.json"


class ReportError(FuzzyhError):
    """A run folder or truth file the report cannot use."""


@dataclass
class Table:
    """Rows of detections (a run) or of true objects (truth) as columns. ``keys`` pairs
    (recording, frame) per row; ``xyxy`` (N, 4), ``foot`` (N, 2)."""

    recording: np.ndarray
    frame: np.ndarray
    timestamp_s: np.ndarray
    object: np.ndarray
    xyxy: np.ndarray
    foot: np.ndarray
    label: np.ndarray | None = None
    score: np.ndarray | None = None
    on_track: np.ndarray | None = None  # float: 1, 0 or NaN (no rails)
    distance_m: np.ndarray | None = None  # truth only
    distances: dict[str, np.ndarray] = field(default_factory=dict)  # run only: estimator -> metres
    track: np.ndarray | None = None  # run with a tracker only: track id as float, NaN for none
    smoothed: dict[str, np.ndarray] = field(default_factory=dict)  # run with a tracker: estimator -> metres

    def __len__(self) -> int:
        return len(self.frame)

    def take(self, index) -> "Table":
        return Table(
            self.recording[index], self.frame[index], self.timestamp_s[index], self.object[index],
            self.xyxy[index], self.foot[index],
            None if self.label is None else self.label[index], None if self.score is None else self.score[index],
            None if self.on_track is None else self.on_track[index],
            None if self.distance_m is None else self.distance_m[index],
            {k: v[index] for k, v in self.distances.items()},
            None if self.track is None else self.track[index], {k: v[index] for k, v in self.smoothed.items()},
        )  # fmt: skip

    @property
    def estimators(self) -> list[str]:
        return list(self.distances)


@dataclass
class TracksTable:
    """One recording's ``<recording>.tracks.csv``: a row per confirmed track, as columns.
    ``first`` and ``minimum`` map estimator -> smoothed metres at first sight and at the
    closest approach."""

    path: Path
    track: np.ndarray  # int
    label: np.ndarray  # str
    first_frame: np.ndarray  # int
    first_time_s: np.ndarray
    last_frame: np.ndarray  # int
    last_time_s: np.ndarray
    frames: np.ndarray  # int
    on_track_frames: np.ndarray  # int
    closing_speed_mps: np.ndarray
    time_to_reach_s: np.ndarray  # NaN where not closing
    first: dict[str, np.ndarray] = field(default_factory=dict)
    minimum: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.track)


@dataclass
class Run:
    """A run folder: its detections, the CSV files read and what the manifest says."""

    directory: Path
    detections: Table
    files: list[Path]
    manifest: dict
    failed: list[str]  # recording ids the manifest marks failed
    recordings: list[str] = field(default_factory=list)  # processed, even those without a detection
    tracks: dict[str, TracksTable] = field(default_factory=dict)  # recording -> its tracks table (runs with a tracker)

    @property
    def tracked(self) -> bool:
        """Whether the run's results carry track ids (the pipeline had a tracker)."""
        return self.detections.track is not None


def _floats(values: list[str], where: str, column: str) -> np.ndarray:
    try:
        return np.array([float(v) if v.strip() != "" else np.nan for v in values], dtype=np.float64)
    except ValueError as exc:
        raise ReportError(f"{where}: column {column!r}: {exc}") from None


def _read_csv(path: Path, required: tuple[str, ...]) -> tuple[list[str], dict[str, list[str]]] | None:
    """Header and columns of a CSV, or None when its header lacks a required column."""
    return read_csv_columns(path, required, ReportError)


def _table(columns: dict[str, list[str]], where: str) -> Table:
    n = len(columns["frame"])
    xyxy = np.stack([_floats(columns[c], where, c) for c in ("x1", "y1", "x2", "y2")], axis=1).reshape(n, 4)
    foot = np.stack([_floats(columns[c], where, c) for c in ("foot_u", "foot_v")], axis=1).reshape(n, 2)
    frame = _floats(columns["frame"], where, "frame")
    if np.isnan(frame).any():
        raise ReportError(f"{where}: column 'frame' has an empty value")
    return Table(
        recording=np.array(columns["recording"], dtype=object),
        frame=frame.astype(np.int64),
        timestamp_s=_floats(columns["timestamp_s"], where, "timestamp_s"),
        object=np.array(columns["object"], dtype=object),
        xyxy=xyxy,
        foot=foot,
    )


def concatenate(tables: list[Table], estimators: list[str]) -> Table:
    """Join tables; an estimator a table lacks is NaN in its rows."""
    if not tables:
        empty = np.zeros(0)
        return Table(
            np.zeros(0, dtype=object), np.zeros(0, dtype=np.int64), empty, np.zeros(0, dtype=object),
            np.zeros((0, 4)), np.zeros((0, 2)), np.zeros(0, dtype=object), empty, empty, None,
            {e: empty for e in estimators},
        )  # fmt: skip

    def cat(attr):
        return np.concatenate([getattr(t, attr) for t in tables])

    def per_estimator(attr: str) -> dict[str, np.ndarray]:
        names = [e for e in estimators if any(e in getattr(t, attr) for t in tables)]
        return {e: np.concatenate([getattr(t, attr).get(e, np.full(len(t), np.nan)) for t in tables]) for e in names}

    tracked = any(t.track is not None for t in tables)
    track = np.concatenate([t.track if t.track is not None else np.full(len(t), np.nan) for t in tables]) if tracked else None
    distances = {e: np.concatenate([t.distances.get(e, np.full(len(t), np.nan)) for t in tables]) for e in estimators}
    return Table(
        cat("recording"), cat("frame"), cat("timestamp_s"), cat("object"), cat("xyxy"), cat("foot"),
        cat("label"), cat("score"), cat("on_track"), None, distances, track, per_estimator("smoothed"),
    )  # fmt: skip


def read_manifest(run_dir: Path) -> dict:
    """The run's manifest, or {} when there is none; a manifest that is not a JSON object is an
    error (it means the folder is not what the user thinks)."""
    path = run_dir / MANIFEST_NAME
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ReportError(f"{path}: not readable as JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ReportError(f"{path}: expected a JSON object, found {type(data).__name__}")
    return data


def _manifest_csvs(run_dir: Path, manifest: dict) -> tuple[list[Path], list[str]]:
    """CSV files the manifest lists (resolved inside the run folder when the run was moved) and
    the ids of failed recordings."""
    files, failed = [], []
    entries = manifest.get("recordings")
    for entry in entries if isinstance(entries, list) else []:
        if not isinstance(entry, dict):
            continue
        if entry.get("status") == "failed":
            failed.append(str(entry.get("recording", "?")))
        outputs = entry.get("outputs")
        for out in outputs if isinstance(outputs, list) else []:
            if isinstance(out, str) and out.endswith(".csv"):
                p = Path(out)
                files.append(p if p.exists() else run_dir / p.name)
    return files, failed


def load_run(run_dir: Path) -> Run:
    """Every results CSV of a run folder: those the manifest lists, and any other ``*.csv`` in
    the folder whose header is a results header."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ReportError(f"{run_dir}: not a folder (RUN_DIR is the output folder of `fuzzyh-batch run`)")
    manifest = read_manifest(run_dir)
    listed, failed = _manifest_csvs(run_dir, manifest)
    # the manifest's paths and the folder's may spell one file differently: compare resolved
    candidates = list(dict.fromkeys(p.resolve() for p in [*listed, *sorted(run_dir.glob("*.csv"))]))
    tables, files, estimators = [], [], []
    for path in candidates:
        if not path.exists():
            continue
        read = _read_csv(path, RESULT_COLUMNS)
        if read is None:
            continue  # e.g. a truth.csv kept beside the results
        header, columns = read
        table = _table(columns, str(path))
        table.label = np.array(columns["label"], dtype=object)
        table.score = _floats(columns["score"], str(path), "score")
        table.on_track = _floats(columns["on_track"], str(path), "on_track")
        if TRACK_COLUMN in columns:
            table.track = _floats(columns[TRACK_COLUMN], str(path), TRACK_COLUMN)
        for h in header:
            if h.startswith(DISTANCE_PREFIX):
                name = h[len(DISTANCE_PREFIX) :]
                table.distances[name] = _floats(columns[h], str(path), h)
                if name not in estimators:
                    estimators.append(name)
            elif h.startswith(SMOOTHED_PREFIX):
                table.smoothed[h[len(SMOOTHED_PREFIX) :]] = _floats(columns[h], str(path), h)
        tables.append(table)
        files.append(path)
    if not files:
        raise ReportError(
            f"{run_dir}: no results CSV found (a CSV with columns {','.join(RESULT_COLUMNS)},distance_<estimator>...; "
            "add the csv writer to the pipeline)"
        )
    detections = concatenate(tables, estimators)
    # a recording with no detection has a CSV with a header only, named after the recording
    recordings = list(dict.fromkeys([*detections.recording.tolist(), *(p.stem for p in files)]))
    tracks = {}
    for path in files:
        tracks_path = path.with_name(path.stem + TRACKS_SUFFIX)
        if tracks_path.exists():
            tracks[path.stem] = load_tracks(tracks_path)
    return Run(run_dir, detections, files, manifest, failed, recordings, tracks)


def load_tracks(path: Path) -> TracksTable:
    """A ``<recording>.tracks.csv`` (see :class:`TracksTable`)."""
    read = _read_csv(path, TRACKS_COLUMNS)
    if read is None:
        raise ReportError(f"{path}: not a tracks file: the header must have the columns {','.join(TRACKS_COLUMNS)}")
    header, columns = read
    where = str(path)

    def ints(name: str) -> np.ndarray:
        values = _floats(columns[name], where, name)
        if np.isnan(values).any():
            raise ReportError(f"{where}: column {name!r} has an empty value")
        return values.astype(np.int64)

    first = {h[len("first_") :]: _floats(columns[h], where, h) for h in header if h.startswith("first_") and h not in TRACKS_COLUMNS}
    minimum = {h[len("min_") :]: _floats(columns[h], where, h) for h in header if h.startswith("min_")}
    return TracksTable(
        path, ints("track"), np.array(columns["label"], dtype=object), ints("first_frame"),
        _floats(columns["first_time_s"], where, "first_time_s"), ints("last_frame"),
        _floats(columns["last_time_s"], where, "last_time_s"), ints("frames"), ints("on_track_frames"),
        _floats(columns["closing_speed_mps"], where, "closing_speed_mps"),
        _floats(columns["time_to_reach_s"], where, "time_to_reach_s"), first, minimum,
    )  # fmt: skip


def load_truth(path: Path) -> Table:
    path = Path(path)
    if not path.is_file():
        raise ReportError(f"{path}: truth file not found")
    read = _read_csv(path, TRUTH_COLUMNS)
    if read is None:
        raise ReportError(f"{path}: not a truth file: the header must have the columns {','.join(TRUTH_COLUMNS)}")
    _, columns = read
    table = _table(columns, str(path))
    table.distance_m = _floats(columns["distance_m"], str(path), "distance_m")
    return table
