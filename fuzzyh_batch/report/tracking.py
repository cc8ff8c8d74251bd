"""Tracking against the truth (MOTA, IDF1, identity switches with motmetrics) and what the
offline smoothing did to the distance errors.

Which true objects count: a true object whose whole body is hidden behind nearer ones in a
frame (every point of a 5 x 5 grid over its box inside a nearer object's box) cannot be seen,
so that row is left out; a person hidden for longer than ``max_hidden_s`` at a stretch
(``HIDDEN_LIMIT_S``, 2 s) cannot be followed through it by any tracker that sees only them, so
that person is left out altogether, and the tracked detections matched to them are left out too
(as "don't care"), not counted as false positives.

Hypotheses are the detections the tracker gave a track (the ``track`` column); detections
without one are not tracker output. Candidate pairs are those of the report's matching (IoU,
or foot point for tiny boxes); motmetrics' accumulator does the CLEAR-MOT assignment over them
(distance 1 - IoU, foot-point pairs after every IoU pair) and the identity (IDF1) matching.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fuzzyh_batch.report.data import Table
from fuzzyh_batch.report.matching import MatchConfig, Matches, iou_matrix, match_frame

HIDDEN_LIMIT_S = 2.0
GRID = np.linspace(0.05, 0.95, 5)
MOT_METRICS = (
    "num_frames", "num_objects", "num_unique_objects", "num_predictions", "mota", "motp", "idf1", "idp", "idr",
    "num_switches", "num_false_positives", "num_misses", "num_fragmentations", "mostly_tracked", "mostly_lost",
)  # fmt: skip


@dataclass
class TrackingResult:
    recording: str
    truth_rows: int  # true object-frames evaluated
    hidden_rows: int  # true rows left out: the whole body hidden
    excluded_objects: list[str]  # true objects left out: hidden longer than the limit
    tracks: int  # distinct track ids in the run
    mota: float
    motp: float  # mean (1 - IoU) of the matched pairs (lower is better)
    idf1: float
    idp: float
    idr: float
    switches: int
    false_positives: int
    misses: int
    fragmentations: int
    mostly_tracked: int
    mostly_lost: int
    unique_objects: int

    @property
    def switches_per_1000(self) -> float:
        return 1000.0 * self.switches / self.truth_rows if self.truth_rows else math.nan


@dataclass
class SmoothingRow:
    """Distance errors of the raw and the smoothed distances over the same matched pairs."""

    recording: str  # "all" for every recording together
    estimator: str
    n: int
    raw_median_pct: float
    smoothed_median_pct: float
    raw_mae_pct: float
    smoothed_mae_pct: float
    raw_p95_pct: float
    smoothed_p95_pct: float

    @property
    def ratio(self) -> float:
        """Smoothed median error over raw median error (below 1: smoothing helped)."""
        return self.smoothed_median_pct / self.raw_median_pct if self.raw_median_pct > 0 else math.nan


@dataclass
class TrackingReport:
    recordings: list[TrackingResult] = field(default_factory=list)
    overall: TrackingResult | None = None
    smoothing: list[SmoothingRow] = field(default_factory=list)


def hidden_rows(truth: Table) -> np.ndarray:
    """(N,) bool per true row: every point of a 5 x 5 grid over its box lies inside the box of
    a nearer true object of the same frame."""
    hidden = np.zeros(len(truth), dtype=bool)
    order = np.lexsort((truth.frame, truth.recording.astype(str)))
    keys = list(zip(truth.recording[order].tolist(), truth.frame[order].tolist()))
    start = 0
    for end in range(1, len(order) + 1):
        if end < len(order) and keys[end] == keys[start]:
            continue
        idx = order[start:end]
        start = end
        if len(idx) < 2:
            continue
        box, dist = truth.xyxy[idx], truth.distance_m[idx]
        # grid points of every box: (n, 25, 2)
        gx = box[:, 0:1] + (box[:, 2:3] - box[:, 0:1]) * GRID[None, :]
        gy = box[:, 1:2] + (box[:, 3:4] - box[:, 1:2]) * GRID[None, :]
        px = np.repeat(gx, len(GRID), axis=1)
        py = np.tile(gy, (1, len(GRID)))
        inside = (
            (px[:, :, None] >= box[None, None, :, 0]) & (px[:, :, None] <= box[None, None, :, 2])
            & (py[:, :, None] >= box[None, None, :, 1]) & (py[:, :, None] <= box[None, None, :, 3])
        )  # fmt: skip (object, point, other)
        nearer = dist[None, :] < dist[:, None]
        covered = (inside & nearer[:, None, :]).any(axis=2).all(axis=1)
        hidden[idx] = covered
    return hidden


def long_hidden_objects(truth: Table, hidden: np.ndarray, limit_s: float = HIDDEN_LIMIT_S) -> set[tuple[str, str]]:
    """(recording, object) of the true objects hidden for longer than ``limit_s`` at a stretch
    (consecutive rows of the object, by frame; a stretch lasts from its first hidden row to the
    next row that is not hidden)."""
    out = set()
    keys = np.array([f"{r}\x00{o}" for r, o in zip(truth.recording.tolist(), truth.object.tolist())], dtype=object)
    for key in np.unique(keys):
        rows = np.flatnonzero(keys == key)
        rows = rows[np.argsort(truth.frame[rows], kind="stable")]
        h, t = hidden[rows], truth.timestamp_s[rows]
        if not h.any():
            continue
        step = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
        starts = np.flatnonzero(h & ~np.r_[False, h[:-1]])
        ends = np.flatnonzero(h & ~np.r_[h[1:], False])
        longest = max(t[e] - t[s] + step for s, e in zip(starts, ends))
        if longest > limit_s:
            recording, obj = key.split("\x00")
            out.add((recording, obj))
    return out


def _groups(table: Table, rows: np.ndarray) -> dict[tuple[str, int], np.ndarray]:
    out: dict[tuple[str, int], list[int]] = {}
    for i, key in zip(rows.tolist(), zip(table.recording[rows].tolist(), table.frame[rows].tolist())):
        out.setdefault(key, []).append(i)
    return {k: np.asarray(v) for k, v in out.items()}


def tracking_metrics(detections: Table, truth: Table, config: MatchConfig = MatchConfig(), hidden_limit_s: float = HIDDEN_LIMIT_S) -> tuple[list[TrackingResult], TrackingResult | None]:
    """Per recording and over all recordings; empty when the run has no tracks."""
    import motmetrics as mm  # pandas-based: imported only when a run has tracks

    if detections.track is None:
        return [], None
    hidden = hidden_rows(truth)
    excluded = long_hidden_objects(truth, hidden, hidden_limit_s)
    excluded_row = np.array([(r, o) in excluded for r, o in zip(truth.recording.tolist(), truth.object.tolist())], dtype=bool)
    tracked = np.flatnonzero(np.isfinite(detections.track))
    det_groups = _groups(detections, tracked)
    truth_groups = _groups(truth, np.arange(len(truth)))
    recordings = list(dict.fromkeys(truth.recording.tolist()))
    accumulators, results = [], []
    for recording in recordings:
        acc = mm.MOTAccumulator(auto_id=False)
        frames = sorted({f for (r, f) in truth_groups if r == recording} | {f for (r, f) in det_groups if r == recording})
        rows_used = hidden_used = 0
        for frame in frames:
            t_idx = truth_groups.get((recording, frame), np.zeros(0, dtype=np.int64))
            d_idx = det_groups.get((recording, frame), np.zeros(0, dtype=np.int64))
            if len(t_idx) and len(d_idx):
                # tracked detections that belong to a true object left out are "don't care"
                pairs = match_frame(detections.xyxy[d_idx], detections.foot[d_idx], truth.xyxy[t_idx], truth.foot[t_idx], config)
                ignore = {d for d, t, _ in pairs if excluded_row[t_idx[t]] or hidden[t_idx[t]]}
                d_idx = np.array([d for k, d in enumerate(d_idx.tolist()) if k not in ignore], dtype=np.int64)
            keep = ~(excluded_row[t_idx] | hidden[t_idx]) if len(t_idx) else np.zeros(0, dtype=bool)
            hidden_used += int((hidden[t_idx] & ~excluded_row[t_idx]).sum()) if len(t_idx) else 0
            t_idx = t_idx[keep]
            rows_used += len(t_idx)
            dist = _distances(detections, truth, d_idx, t_idx, config)
            acc.update(
                [str(o) for o in truth.object[t_idx].tolist()],
                [int(v) for v in detections.track[d_idx].tolist()],
                dist,
                frameid=int(frame),
            )
        accumulators.append(acc)
        track_ids = np.unique(detections.track[tracked][detections.recording[tracked] == recording])
        results.append((recording, rows_used, hidden_used, sorted(o for r, o in excluded if r == recording), len(track_ids)))
    host = mm.metrics.create()
    summary = host.compute_many(accumulators, metrics=list(MOT_METRICS), names=recordings, generate_overall=True)
    out = []
    for recording, rows_used, hidden_used, left_out, n_tracks in results:
        out.append(_result(summary.loc[recording], recording, rows_used, hidden_used, left_out, n_tracks))
    overall = _result(
        summary.loc["OVERALL"], "all", sum(r[1] for r in results), sum(r[2] for r in results),
        [f"{r}:{o}" for r, o in sorted(excluded)], sum(r[4] for r in results),
    )  # fmt: skip
    return out, overall


def _distances(detections: Table, truth: Table, d_idx, t_idx, config: MatchConfig) -> np.ndarray:
    """(truth, hypothesis) distances for motmetrics: 1 - IoU for IoU candidates, 1 + foot
    distance / tolerance (after every IoU pair) for tiny-box foot candidates, NaN otherwise."""
    if not len(t_idx) or not len(d_idx):
        return np.full((len(t_idx), len(d_idx)), np.nan)
    tb, db = truth.xyxy[t_idx], detections.xyxy[d_idx]
    iou = iou_matrix(tb, db)
    foot = np.linalg.norm(truth.foot[t_idx][:, None, :] - detections.foot[d_idx][None, :, :], axis=2)
    true_h = tb[:, 3] - tb[:, 1]
    det_h = db[:, 3] - db[:, 1]
    tiny = (true_h[:, None] < config.tiny_box_px) | (det_h[None, :] < config.tiny_box_px)
    tolerance = np.maximum(config.foot_tolerance_px, 0.5 * true_h)[:, None]
    by_iou = iou >= config.iou_threshold
    by_foot = ~by_iou & tiny & (foot <= tolerance)
    return np.where(by_iou, 1.0 - iou, np.where(by_foot, 1.0 + foot / tolerance, np.nan))


def _result(row, recording, rows_used, hidden_used, left_out, n_tracks) -> TrackingResult:
    def num(key, kind=float):
        value = row[key]
        return kind(value) if value == value else (math.nan if kind is float else 0)

    return TrackingResult(
        recording=recording, truth_rows=rows_used, hidden_rows=hidden_used, excluded_objects=list(left_out),
        tracks=n_tracks, mota=num("mota"), motp=num("motp"), idf1=num("idf1"), idp=num("idp"), idr=num("idr"),
        switches=num("num_switches", int), false_positives=num("num_false_positives", int),
        misses=num("num_misses", int), fragmentations=num("num_fragmentations", int),
        mostly_tracked=num("mostly_tracked", int), mostly_lost=num("mostly_lost", int),
        unique_objects=num("num_unique_objects", int),
    )  # fmt: skip


def raw_and_smoothed(detections: Table, truth: Table, matches: Matches, name: str, select: np.ndarray | None = None):
    """|error| in per cent of the raw and of the smoothed distances of estimator ``name`` over
    the measurable matched pairs (and ``select``, a mask over the pairs) where both are given."""
    raw, smoothed = detections.distances.get(name), detections.smoothed.get(name)
    if raw is None or smoothed is None:
        return np.zeros(0), np.zeros(0)
    use = matches.measurable if select is None else matches.measurable & select
    t = truth.distance_m[matches.truth][use]
    r, s = raw[matches.detection][use], smoothed[matches.detection][use]
    ok = np.isfinite(r) & np.isfinite(s) & np.isfinite(t) & (t > 0)
    return 100.0 * np.abs(r[ok] - t[ok]) / t[ok], 100.0 * np.abs(s[ok] - t[ok]) / t[ok]


def smoothing_rows(detections: Table, truth: Table, matches: Matches, recordings: list[str]) -> list[SmoothingRow]:
    """Raw against smoothed distance errors per estimator that has smoothed distances, over the
    measurable matched pairs where both are given: every recording together, then each."""
    if not detections.smoothed:
        return []
    rec = detections.recording[matches.detection]
    out = []
    for recording in ["all", *recordings]:
        select = None if recording == "all" else rec == recording
        for name in detections.smoothed:
            er, es = raw_and_smoothed(detections, truth, matches, name, select)
            if not len(er):
                continue
            out.append(
                SmoothingRow(
                    recording, name, len(er), float(np.median(er)), float(np.median(es)), float(er.mean()),
                    float(es.mean()), float(np.percentile(er, 95)), float(np.percentile(es, 95)),
                )
            )
    return out
