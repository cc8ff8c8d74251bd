"""The shared data model: what flows between the stages of a pipeline.

One module, so that every stage, writer and plugin speaks the same types. Per-frame
collections (``Detections``, ``DistanceEstimates``) are column-oriented numpy arrays, in the
style of supervision's ``Detections``: stages work on all objects of a frame at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

# Reasons a distance is NaN or to be read with care. Estimators use these names; writers
# and reports rely on them.
REASON_ABOVE_HORIZON = "above_horizon"  # foot point at/above the horizon or behind the camera
REASON_EXTRAPOLATED = "extrapolated"  # outside the calibrated range: value given, trust less
REASON_NO_RAILS = "no_rails"  # the estimator needs rails and the frame has none
REASON_OFF_TRACK = "off_track"  # the foot point is not near the rails the estimator needs
REASON_INVALID = "invalid"  # the estimator produced a negative or non-finite number
REASON_UNSUPPORTED = "unsupported"  # e.g. no height known for this label


@dataclass(slots=True)
class Frame:
    """One image of a recording.

    ``image`` is what detectors see: 8-bit after a reader's normalisation, else as read
    (uint8 or uint16, HxW mono or HxWx3 BGR). ``raw`` keeps the frame as it came from the
    recording (e.g. 16-bit radiometric counts) when normalisation changed it, else None.
    ``source_name`` is the frame's own name in the recording where it has one (the image
    file's name for the ``images`` reader), so that labels made per file find their frame.
    """

    recording: str
    index: int
    timestamp_ns: int
    image: np.ndarray
    raw: np.ndarray | None = None
    source_name: str | None = None

    @property
    def timestamp_s(self) -> float:
        return self.timestamp_ns * 1e-9

    @property
    def height(self) -> int:
        return int(self.image.shape[0])

    @property
    def width(self) -> int:
        return int(self.image.shape[1])

    @property
    def is_colour(self) -> bool:
        return self.image.ndim == 3 and self.image.shape[2] >= 3


@dataclass(slots=True, frozen=True)
class Detection:
    """One detected object: a box in pixels (x1, y1) top-left, (x2, y2) bottom-right."""

    x1: float
    y1: float
    x2: float
    y2: float
    score: float
    label: str
    track_id: int | None = None

    @property
    def foot_point(self) -> tuple[float, float]:
        """Where the object meets the ground: the bottom centre of its box."""
        return ((self.x1 + self.x2) / 2.0, self.y2)

    @property
    def height(self) -> float:
        return self.y2 - self.y1

    @property
    def width(self) -> float:
        return self.x2 - self.x1


class Detections:
    """All detections of one frame as columns: ``xyxy`` (N, 4), ``score`` (N,),
    ``label`` (N,) str, ``track_id`` (N,) int64 with -1 for "no track"."""

    __slots__ = ("xyxy", "score", "label", "track_id")

    def __init__(
        self,
        xyxy: np.ndarray | Sequence[Sequence[float]] | None = None,
        score: np.ndarray | Sequence[float] | None = None,
        label: np.ndarray | Sequence[str] | None = None,
        track_id: np.ndarray | Sequence[int] | None = None,
    ):
        self.xyxy = np.asarray(xyxy if xyxy is not None else np.zeros((0, 4)), dtype=np.float64).reshape(-1, 4)
        n = len(self.xyxy)
        self.score = np.asarray(score if score is not None else np.ones(n), dtype=np.float64).reshape(n)
        if label is None:
            label = ["object"] * n
        self.label = np.asarray(label, dtype=object).reshape(n)
        self.track_id = (
            np.full(n, -1, dtype=np.int64) if track_id is None else np.asarray(track_id, dtype=np.int64).reshape(n)
        )

    @classmethod
    def empty(cls) -> "Detections":
        return cls()

    @classmethod
    def from_list(cls, items: Sequence[Detection]) -> "Detections":
        if not items:
            return cls()
        return cls(
            xyxy=[(d.x1, d.y1, d.x2, d.y2) for d in items],
            score=[d.score for d in items],
            label=[d.label for d in items],
            track_id=[-1 if d.track_id is None else d.track_id for d in items],
        )

    def __len__(self) -> int:
        return len(self.xyxy)

    def __iter__(self) -> Iterator[Detection]:
        for i in range(len(self)):
            yield self[i]

    def __getitem__(self, index):
        if isinstance(index, (int, np.integer)):
            x1, y1, x2, y2 = (float(v) for v in self.xyxy[index])
            tid = int(self.track_id[index])
            return Detection(x1, y1, x2, y2, float(self.score[index]), str(self.label[index]), None if tid < 0 else tid)
        return Detections(self.xyxy[index], self.score[index], self.label[index], self.track_id[index])

    def __repr__(self) -> str:
        return f"Detections(n={len(self)})"

    @property
    def foot_points(self) -> np.ndarray:
        """(N, 2) array of (u, v): bottom centre of each box (a new array)."""
        xyxy = self.xyxy
        out = np.empty((len(xyxy), 2))
        np.add(xyxy[:, 0], xyxy[:, 2], out=out[:, 0])
        out[:, 0] *= 0.5
        out[:, 1] = xyxy[:, 3]
        return out

    @property
    def heights(self) -> np.ndarray:
        return self.xyxy[:, 3] - self.xyxy[:, 1]

    @property
    def widths(self) -> np.ndarray:
        return self.xyxy[:, 2] - self.xyxy[:, 0]

    @staticmethod
    def concatenate(parts: Sequence["Detections"]) -> "Detections":
        parts = [p for p in parts if len(p)]
        if not parts:
            return Detections()
        return Detections(
            np.concatenate([p.xyxy for p in parts]),
            np.concatenate([p.score for p in parts]),
            np.concatenate([p.label for p in parts]),
            np.concatenate([p.track_id for p in parts]),
        )


@dataclass(slots=True)
class Rails:
    """The two rails of the track in the image, as polylines of (u, v) points.

    Each polyline is an (K, 2) array sorted by increasing v (top of the image first); the rail
    is known between its first and last row. ``gauge_m`` is the real distance between the rails,
    which converts metres to pixels at a given row. ``clearance_m`` is how far beyond each rail
    an object still counts as on the track (set by the rail finder from its parameters).

    ``found_top_row`` is the farthest row on which the finder found the rails in the image;
    rows above it, up to ``top_row``, are **extrapolated**: the finder continued the track
    there from a model fitted to what it found (where the rails are too far, too faint or
    hidden to be seen). Left at None it is set to ``top_row``: every row found. ``u_at``,
    ``gauge_px`` and ``contains`` use the whole polylines, found and extrapolated; whoever
    measures on the rails (a gauge, a mark) takes ``found()``.

    ``gauge_top_row`` is the farthest row on which the finder measured both rails. Between it
    and ``found_top_row`` one rail was hidden (a person stands beside it) and follows the
    other, seen one towards their vanishing point: the track is found there, but its gauge is
    the finder's model, not a measurement. Left at None it is ``found_top_row``.

    ``pitch_offset_px`` is how far this frame's picture has moved vertically against the
    calibration, in pixels: ``v_observed = v_calibrated + pitch_offset_px`` (+ = the scene
    appears lower, the camera pitched up), so a foot row corrected for the camera's pitch is
    ``v - pitch_offset_px``; None when unknown. ``pitch_reason`` says why it is None, or
    ``held`` when it is the last frame's measurement kept (see fuzzyh_batch.motion).
    """

    left: np.ndarray
    right: np.ndarray
    gauge_m: float = 1.435
    clearance_m: float = 0.0
    found_top_row: float | None = None
    pitch_offset_px: float | None = None
    pitch_reason: str | None = None
    gauge_top_row: float | None = None

    def __post_init__(self):
        self.left = _sorted_polyline(self.left)
        self.right = _sorted_polyline(self.right)
        top = self.top_row
        found = top if self.found_top_row is None else float(self.found_top_row)
        self.found_top_row = float(min(max(found, top), self.bottom_row))
        paired = self.found_top_row if self.gauge_top_row is None else float(self.gauge_top_row)
        self.gauge_top_row = float(min(max(paired, self.found_top_row), self.bottom_row))

    @property
    def top_row(self) -> float:
        """The farthest (smallest) image row where both rails are known (found or extrapolated)."""
        return float(max(self.left[0, 1], self.right[0, 1]))

    @property
    def bottom_row(self) -> float:
        return float(min(self.left[-1, 1], self.right[-1, 1]))

    @property
    def extrapolated(self) -> bool:
        """Whether some rows (above ``found_top_row``) were extrapolated rather than found."""
        return self.found_top_row > self.top_row

    def found(self) -> "Rails":
        """The rails on the rows the finder found them on only (self when nothing was
        extrapolated)."""
        if not self.extrapolated:
            return self
        left, right = (_clip_above(p, self.found_top_row) for p in (self.left, self.right))
        return Rails(
            left, right, gauge_m=self.gauge_m, clearance_m=self.clearance_m,
            pitch_offset_px=self.pitch_offset_px, pitch_reason=self.pitch_reason, gauge_top_row=self.gauge_top_row,
        )  # fmt: skip

    def extrapolated_part(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The left and right polylines from ``top_row`` down to ``found_top_row`` (the part
        of the track the finder extrapolated), or None when there is none."""
        if not self.extrapolated:
            return None
        return tuple(_clip_below(p, self.found_top_row) for p in (self.left, self.right))

    def u_at(self, v) -> tuple[np.ndarray, np.ndarray]:
        """u of the left and right rail at row(s) v; NaN outside the rows where the rail is known."""
        v = np.asarray(v, dtype=np.float64)
        return _interp(self.left, v), _interp(self.right, v)

    def gauge_px(self, v) -> np.ndarray:
        """Distance between the rails in pixels at row(s) v (NaN where unknown)."""
        ul, ur = self.u_at(v)
        return ur - ul

    def contains(self, u, v, clearance_m: float | None = None) -> np.ndarray:
        """Whether point(s) (u, v) lie between the rails, widened on each side by the clearance
        (metres, converted to pixels at that row through the gauge). False where the rails are
        not known at that row (found or extrapolated)."""
        clearance = self.clearance_m if clearance_m is None else clearance_m
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        ul, ur = self.u_at(v)
        margin = (ur - ul) * (clearance / self.gauge_m)
        with np.errstate(invalid="ignore"):
            return (u >= ul - margin) & (u <= ur + margin) & (ur > ul)


def _clip_above(polyline: np.ndarray, v: float) -> np.ndarray:
    """The part of a polyline on rows v and below (its point at row v included)."""
    keep = polyline[polyline[:, 1] > v]
    return np.vstack([[float(np.interp(v, polyline[:, 1], polyline[:, 0])), v], keep])


def _clip_below(polyline: np.ndarray, v: float) -> np.ndarray:
    """The part of a polyline on rows v and above (its point at row v included)."""
    keep = polyline[polyline[:, 1] < v]
    return np.vstack([keep, [float(np.interp(v, polyline[:, 1], polyline[:, 0])), v]])


def compensated_foot_points(detections: Detections, rails: Rails | None) -> np.ndarray:
    """(N, 2) foot points (u, v) to map through a calibration: the foot row less the frame's
    camera pitch offset when its rails carry one (``Rails.pitch_offset_px``; + = the scene
    appears lower, so the compensated row is v - offset), else the foot points as detected.
    The one place that applies the offset, so that every ground-plane user agrees."""
    foot = detections.foot_points
    offset = getattr(rails, "pitch_offset_px", None) if rails is not None else None
    if offset is not None and np.isfinite(offset) and offset != 0.0:
        foot[:, 1] -= offset
    return foot


def _sorted_polyline(points) -> np.ndarray:
    arr = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(arr) < 2:
        raise ValueError("a rail polyline needs at least two points")
    return arr[np.argsort(arr[:, 1], kind="stable")]


def _interp(polyline: np.ndarray, v: np.ndarray) -> np.ndarray:
    vs, us = polyline[:, 1], polyline[:, 0]
    out = np.interp(v, vs, us)
    outside = (v < vs[0]) | (v > vs[-1])
    return np.where(outside, np.nan, out)


@dataclass(slots=True, frozen=True)
class DistanceEstimate:
    """One estimator's distance for one object: metres, or NaN with a reason."""

    estimator: str
    metres: float
    reason: str | None = None

    @property
    def valid(self) -> bool:
        return math.isfinite(self.metres)


class DistanceEstimates:
    """One estimator's distances for all detections of a frame: ``metres`` (N,) float64 with
    NaN where there is no estimate, ``reasons`` (N,) object, None or a reason name."""

    __slots__ = ("estimator", "metres", "reasons")

    def __init__(self, estimator: str, metres, reasons=None):
        self.estimator = estimator
        self.metres = np.asarray(metres, dtype=np.float64).reshape(-1)
        n = len(self.metres)
        # np.empty of dtype object is filled with None, and cheaper than np.full (per-frame path)
        self.reasons = np.empty(n, dtype=object) if reasons is None else np.asarray(reasons, dtype=object).reshape(n)

    def __len__(self) -> int:
        return len(self.metres)

    def __getitem__(self, i: int) -> DistanceEstimate:
        r = self.reasons[i]
        return DistanceEstimate(self.estimator, float(self.metres[i]), None if r is None else str(r))

    def sanitised(self) -> "DistanceEstimates":
        """The same estimates with every negative or non-finite number turned to NaN, so that
        no wrong number reaches a writer; such entries get reason ``invalid`` unless they
        already carry one."""
        with np.errstate(invalid="ignore"):
            if (self.metres >= 0).all() and (self.metres < np.inf).all():  # the common case: all good
                return self
            bad = ~np.isfinite(self.metres) | (self.metres < 0)
        metres = self.metres.copy()
        reasons = self.reasons.copy()
        metres[bad] = np.nan
        missing = bad & np.array([r is None or r == REASON_EXTRAPOLATED for r in reasons], dtype=bool)
        reasons[missing] = REASON_INVALID
        return DistanceEstimates(self.estimator, metres, reasons)


@dataclass(slots=True)
class FrameResult:
    """Everything the pipeline found in one frame, as the writers receive it.

    ``estimates`` maps estimator name to its estimates, in pipeline order. ``on_track`` is a
    bool per detection, or None when the frame has no rails.
    """

    frame: Frame
    detections: Detections
    rails: Rails | None
    estimates: dict[str, DistanceEstimates]
    on_track: np.ndarray | None = None


@dataclass(slots=True)
class RecordingInfo:
    """What a stage may know about the recording it processes."""

    id: str
    path: Path | None
    pipeline_name: str
    estimator_names: list[str] = field(default_factory=list)
    tracker: str | None = None  # the pipeline's tracker stage, when it has one


@dataclass(slots=True)
class Track:
    """One confirmed track of a recording, as a tracker gives it at the end: its hits (the
    detections associated with it, in time order) as columns, and per estimator the raw and
    the smoothed distance of each hit and the smoothed rate of change of distance (negative
    while the distance shrinks). ``rate_std_mps`` is the standard deviation of the rate at the
    last hit, per estimator (NaN when unknown)."""

    id: int
    label: str
    frame: np.ndarray  # (K,) int64 frame index
    timestamp_ns: np.ndarray  # (K,) int64
    detection: np.ndarray  # (K,) int64 index of the detection in its frame
    on_track: np.ndarray  # (K,) int8: 1, 0, or -1 for a frame without rails
    distance: dict[str, np.ndarray] = field(default_factory=dict)  # raw, (K,) metres, NaN where none
    smoothed: dict[str, np.ndarray] = field(default_factory=dict)  # (K,) metres, NaN where none
    rate_mps: dict[str, np.ndarray] = field(default_factory=dict)  # (K,) m/s
    rate_std_mps: dict[str, float] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.frame)

    def summary(self, estimators: Sequence[str], closing_from: str | None) -> dict:
        """The track as one row of ``<recording>.tracks.csv`` (None where there is no value):
        first and last frame and time, hits, hits on the track, per estimator the first and
        the least smoothed distance, the closing speed at the last hit from ``closing_from``'s
        smoothed distances, and the time to reach the object at that speed (None unless the
        distance shrinks by more than twice the speed's uncertainty)."""
        row: dict = {
            "track": self.id, "label": self.label,
            "first_frame": int(self.frame[0]), "first_time_s": int(self.timestamp_ns[0]) * 1e-9,
            "last_frame": int(self.frame[-1]), "last_time_s": int(self.timestamp_ns[-1]) * 1e-9,
            "frames": len(self), "on_track_frames": int((self.on_track == 1).sum()),
        }  # fmt: skip
        for name in estimators:
            values = self.smoothed.get(name, np.zeros(0))
            ok = np.flatnonzero(np.isfinite(values))
            row[f"first_{name}"] = float(values[ok[0]]) if len(ok) else None
            row[f"min_{name}"] = float(values[ok].min()) if len(ok) else None
        row["closing_speed_mps"] = row["time_to_reach_s"] = None
        if closing_from is not None and closing_from in self.smoothed:
            values, rates = self.smoothed[closing_from], self.rate_mps[closing_from]
            ok = np.flatnonzero(np.isfinite(values) & np.isfinite(rates))
            if len(ok):
                closing = -float(rates[ok[-1]])
                row["closing_speed_mps"] = closing
                spread = self.rate_std_mps.get(closing_from, math.nan)
                significant = closing > MIN_CLOSING_SPEED_MPS and not closing <= 2.0 * spread
                if significant:
                    row["time_to_reach_s"] = float(values[ok[-1]]) / closing
        return row


MIN_CLOSING_SPEED_MPS = 0.1  # below this an object counts as not closing (no time to reach)


class Tracks:
    """Every confirmed track of a recording. ``estimators`` are the pipeline's estimator names,
    ``closing_from`` the estimator whose smoothed distances give closing speeds."""

    def __init__(self, tracks: Sequence[Track], estimators: Sequence[str], closing_from: str | None = None):
        self.tracks = list(tracks)
        self.estimators = list(estimators)
        self.closing_from = closing_from
        self._index: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def __len__(self) -> int:
        return len(self.tracks)

    def __iter__(self) -> Iterator[Track]:
        return iter(self.tracks)

    @staticmethod
    def _keys(frame, detection) -> np.ndarray:
        return (np.asarray(frame, dtype=np.int64) << 20) + np.asarray(detection, dtype=np.int64)

    def lookup(self, frame, detection) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """For detections given by (frame index, index in the frame) arrays: the track id of
        each (-1 for none) and, per estimator, its smoothed distance (NaN for none)."""
        if self._index is None:  # every hit in one sorted key array: lookups stay vectorised
            def cat(parts, dtype=np.float64):
                return np.concatenate(parts).astype(dtype, copy=False) if parts else np.zeros(0, dtype)

            keys = cat([self._keys(t.frame, t.detection) for t in self.tracks], np.int64)
            order = np.argsort(keys, kind="stable")
            ids = cat([np.full(len(t), t.id) for t in self.tracks], np.int64)[order]
            smoothed = {
                name: cat([t.smoothed.get(name, np.full(len(t), np.nan)) for t in self.tracks])[order]
                for name in self.estimators
            }
            self._index = (keys[order], ids, smoothed)
        keys, ids, smoothed = self._index
        wanted = self._keys(frame, detection).reshape(-1)
        if not len(keys):
            return np.full(len(wanted), -1, np.int64), {n: np.full(len(wanted), np.nan) for n in self.estimators}
        pos = np.minimum(np.searchsorted(keys, wanted), len(keys) - 1)
        found = keys[pos] == wanted
        return np.where(found, ids[pos], -1), {n: np.where(found, v[pos], np.nan) for n, v in smoothed.items()}
