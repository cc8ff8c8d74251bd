"""The objects a review page shows: the run's tracks, or, for a run without a tracker, its
detections grouped into clusters.

A track comes from the tracker (the ``track`` column of the results and the recording's
``<recording>.tracks.csv``). Without a tracker, ``object`` is only an index in the frame, so
detections are grouped here: two detections of one recording are linked when they are at most
``max_gap_frames`` apart in time and their foot points within ``max(link_px, link_height_ratio *
box height)`` in each image direction; a cluster is a connected set of links. It is a grouping
for the eye (two people who cross merge), not a tracker.

Each object gets the numbers a card shows (first and closest distance per estimator, closing
speed, time to reach, on-track share) and three moments to show it at: first sight, closest
approach and the largest disagreement between the estimators.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from fuzzyh_batch.report.data import Run, Table, TracksTable

KIND_TRACK, KIND_CLUSTER = "track", "cluster"
MOMENTS = {"first": "first sight", "closest": "closest approach", "disagreement": "largest disagreement"}
MIN_CLOSING_MPS = 0.1  # slower than this is not closing: no time to reach


@dataclass(frozen=True)
class ClusterConfig:
    max_gap_frames: int = 5
    link_px: float = 3.0
    link_height_ratio: float = 0.5
    min_detections: int = 5  # smaller clusters are counted, not shown


@dataclass
class ReviewObject:
    """One track or one detection cluster of a recording. ``rows`` index the run's detections
    (sorted by time); ``moments`` maps each of :data:`MOMENTS` to a row."""

    recording: str
    kind: str
    id: int
    label: str
    rows: np.ndarray
    first_frame: int
    last_frame: int
    first_time_s: float
    last_time_s: float
    frames: int
    on_track_frames: int
    rails_frames: int  # frames where on-track was known (the frame had rails)
    first: dict[str, float] = field(default_factory=dict)  # estimator -> metres at first sight
    closest: dict[str, float] = field(default_factory=dict)  # estimator -> smallest metres
    closing_speed_mps: float = math.nan
    time_to_reach_s: float = math.nan
    moments: dict[str, int] = field(default_factory=dict)
    smoothed: bool = False  # distances are the tracker's smoothed ones

    @property
    def name(self) -> str:
        return f"{self.kind} {self.id}"

    @property
    def anchor(self) -> str:
        return f"{self.recording}-{self.kind}-{self.id}"

    @property
    def on_track_share(self) -> float:
        return self.on_track_frames / self.frames if self.frames and self.rails_frames else math.nan


@dataclass
class RecordingObjects:
    recording: str
    kind: str  # KIND_TRACK or KIND_CLUSTER
    objects: list[ReviewObject]
    t0: float  # time of the recording's first detection, seconds (times on the page are from here)
    hidden_detections: int = 0  # in clusters too small to show, or not in a confirmed track


def review_objects(run: Run, config: ClusterConfig = ClusterConfig()) -> list[RecordingObjects]:
    """Per recording of the run (in run order), its tracks when the run was tracked, else its
    detection clusters; objects in order of first sight."""
    dets = run.detections
    out = []
    for recording in run.recordings:
        rows = np.nonzero(dets.recording == recording)[0]
        if len(rows):
            rows = rows[np.lexsort((dets.object[rows].astype(str), dets.timestamp_s[rows]))]
        t0 = float(np.nanmin(dets.timestamp_s[rows])) if len(rows) else 0.0
        if run.tracked:
            objects, hidden = _tracks(dets, rows, recording, run.tracks.get(recording))
            kind = KIND_TRACK
        else:
            objects, hidden = _clusters(dets, rows, recording, config)
            kind = KIND_CLUSTER
        objects.sort(key=lambda o: (o.first_time_s, o.id))
        out.append(RecordingObjects(recording, kind, objects, t0, hidden))
    return out


def reference_distance(dets: Table, rows: np.ndarray, smoothed: bool) -> np.ndarray:
    """Per row, the median over the estimators (their smoothed distances when given), NaN where
    none gave one: what "closest" and "closing" are judged on."""
    source = dets.smoothed if smoothed and dets.smoothed else dets.distances
    if not source or not len(rows):
        return np.full(len(rows), np.nan)
    stack = np.stack([v[rows] for v in source.values()])
    with np.errstate(all="ignore"):
        valid = np.isfinite(stack).any(axis=0)
        out = np.full(len(rows), np.nan)
        out[valid] = np.nanmedian(stack[:, valid], axis=0)
    return out


def relative_spread(dets: Table, rows: np.ndarray) -> np.ndarray:
    """Per row, (largest - smallest) / median of the estimators' raw distances; NaN where fewer
    than two estimators gave one."""
    if len(dets.distances) < 2 or not len(rows):
        return np.full(len(rows), np.nan)
    stack = np.stack([v[rows] for v in dets.distances.values()])
    valid = np.isfinite(stack).sum(axis=0) >= 2
    out = np.full(len(rows), np.nan)
    if valid.any():
        s = stack[:, valid]
        out[valid] = (np.nanmax(s, axis=0) - np.nanmin(s, axis=0)) / np.nanmedian(s, axis=0)
    return out


def _moments(dets: Table, rows: np.ndarray, smoothed: bool) -> dict[str, int]:
    ref = reference_distance(dets, rows, smoothed)
    spread = relative_spread(dets, rows)
    moments = {"first": int(rows[0])}
    moments["closest"] = int(rows[np.nanargmin(ref)]) if np.isfinite(ref).any() else int(rows[-1])
    if np.isfinite(spread).any():
        moments["disagreement"] = int(rows[np.nanargmax(spread)])
    return moments


def _closing(dets: Table, rows: np.ndarray) -> tuple[float, float]:
    """Closing speed (m/s, > 0 when the distance shrinks) from a straight-line fit of the
    reference distance over time, and the time to reach the object at that speed from its
    last distance."""
    ref = reference_distance(dets, rows, smoothed=False)
    t = dets.timestamp_s[rows]
    ok = np.isfinite(ref) & np.isfinite(t)
    if ok.sum() < 2 or np.ptp(t[ok]) <= 0:
        return math.nan, math.nan
    slope = float(np.polyfit(t[ok], ref[ok], 1)[0])
    speed = -slope
    last = float(ref[ok][np.argmax(t[ok])])
    return speed, (last / speed if speed > MIN_CLOSING_MPS else math.nan)


def _on_track_counts(dets: Table, rows: np.ndarray) -> tuple[int, int, int]:
    """Frames the object was seen, of them on the track, and with rails known."""
    frames = dets.frame[rows]
    on = dets.on_track[rows] if dets.on_track is not None else np.full(len(rows), np.nan)
    seen = len(np.unique(frames))
    on_frames = len(np.unique(frames[on == 1]))
    known = len(np.unique(frames[np.isfinite(on)]))
    return seen, on_frames, known


def _common_label(dets: Table, rows: np.ndarray) -> str:
    labels = dets.label[rows].tolist() if dets.label is not None else []
    return str(Counter(labels).most_common(1)[0][0]) if labels else "object"


def _per_estimator(values: dict[str, np.ndarray], rows: np.ndarray) -> tuple[dict[str, float], dict[str, float]]:
    first, closest = {}, {}
    for name, v in values.items():
        r = v[rows]
        finite = r[np.isfinite(r)]
        first[name] = float(finite[0]) if len(finite) else math.nan
        closest[name] = float(finite.min()) if len(finite) else math.nan
    return first, closest


def _from_rows(dets: Table, rows: np.ndarray, recording: str, kind: str, oid: int, smoothed: bool) -> ReviewObject:
    frames, on_frames, known = _on_track_counts(dets, rows)
    first, closest = _per_estimator(dets.smoothed if smoothed else dets.distances, rows)
    speed, reach = _closing(dets, rows)
    return ReviewObject(
        recording, kind, oid, _common_label(dets, rows), rows,
        int(dets.frame[rows[0]]), int(dets.frame[rows[-1]]), float(dets.timestamp_s[rows[0]]),
        float(dets.timestamp_s[rows[-1]]), frames, on_frames, known, first, closest, speed, reach,
        _moments(dets, rows, smoothed), smoothed,
    )  # fmt: skip


def _clusters(dets: Table, rows: np.ndarray, recording: str, config: ClusterConfig) -> tuple[list[ReviewObject], int]:
    labels = cluster_detections(dets.frame[rows], dets.foot[rows], dets.xyxy[rows, 3] - dets.xyxy[rows, 1], config)
    objects = []
    sizes = np.bincount(labels) if len(labels) else np.zeros(0, int)
    # clusters numbered by first sight, from 1
    order = list(dict.fromkeys(labels.tolist()))
    for number, c in enumerate((c for c in order if sizes[c] >= config.min_detections), start=1):
        objects.append(_from_rows(dets, rows[labels == c], recording, KIND_CLUSTER, number, smoothed=False))
    hidden = int(sizes[sizes < config.min_detections].sum())
    return objects, hidden


def cluster_detections(frame: np.ndarray, foot: np.ndarray, height: np.ndarray, config: ClusterConfig = ClusterConfig()) -> np.ndarray:
    """Cluster label (0..K-1) per detection of one recording (see the module docstring)."""
    n = len(frame)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    height = np.nan_to_num(np.asarray(height, dtype=np.float64), nan=0.0)
    tol = np.maximum(config.link_px, config.link_height_ratio * height)
    reach = float(tol.max())
    gap = max(int(config.max_gap_frames), 1)
    # one KD-tree query with the largest tolerance (Chebyshev distance, time scaled to it), then
    # each pair checked against its own tolerance
    points = np.column_stack([foot[:, 0], foot[:, 1], frame.astype(np.float64) * (reach / gap)])
    points = np.nan_to_num(points, nan=-1e9)
    pairs = cKDTree(points).query_pairs(reach, p=np.inf, output_type="ndarray")
    if len(pairs):
        a, b = pairs[:, 0], pairs[:, 1]
        pair_tol = np.maximum(tol[a], tol[b])
        du = np.abs(foot[a, 0] - foot[b, 0])
        dv = np.abs(foot[a, 1] - foot[b, 1])
        keep = (du <= pair_tol) & (dv <= pair_tol) & (np.abs(frame[a] - frame[b]) <= gap)
        a, b = a[keep], b[keep]
    else:
        a = b = np.zeros(0, dtype=np.int64)
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels.astype(np.int64)


def _tracks(dets: Table, rows: np.ndarray, recording: str, table: TracksTable | None) -> tuple[list[ReviewObject], int]:
    """Objects for the confirmed tracks: numbers from the tracks table when there is one (the
    tracker's own, from smoothed distances), the rows from the ``track`` column."""
    track = dets.track[rows]  # NaN: not in a confirmed track
    smoothed = bool(dets.smoothed)
    objects = []
    ids = table.track.tolist() if table is not None else sorted(set(track[np.isfinite(track)].astype(np.int64).tolist()))
    for k, tid in enumerate(ids):
        mine = rows[track == tid]
        if not len(mine):
            continue
        obj = _from_rows(dets, mine, recording, KIND_TRACK, int(tid), smoothed)
        if table is not None:
            _take_tracks_row(obj, table, k)
        objects.append(obj)
    return objects, int(np.isnan(track).sum())


def _take_tracks_row(obj: ReviewObject, table: TracksTable, k: int) -> None:
    obj.label = str(table.label[k])
    obj.first_frame, obj.last_frame = int(table.first_frame[k]), int(table.last_frame[k])
    obj.first_time_s, obj.last_time_s = float(table.first_time_s[k]), float(table.last_time_s[k])
    obj.frames, obj.on_track_frames = int(table.frames[k]), int(table.on_track_frames[k])
    obj.first = {e: float(v[k]) for e, v in table.first.items()} or obj.first
    obj.closest = {e: float(v[k]) for e, v in table.minimum.items()} or obj.closest
    obj.closing_speed_mps = float(table.closing_speed_mps[k])
    obj.time_to_reach_s = float(table.time_to_reach_s[k])
    obj.smoothed = True
