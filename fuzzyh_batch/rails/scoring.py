"""Scoring a rail finder on a synthetic recording, end to end: how far its found rails reach,
how close they are to the true rails, and whether the detector's people come out on or off
the track as they really are.

Per frame, as the runner does it: the detector gets the frame (and the last rails as its
hint), the finder the frame; each detection's foot point is tested with ``Rails.contains``.
Detections are paired with the true people greedily (:func:`fuzzyh_batch.report.matching.match_frame`:
IoU >= 0.3, or the foot points close for tiny boxes). A person is *on the track* when the
feet are between the rails (``|lateral| <= gauge / 2``) and *beside* it from ``beside_m``
metres off the centre line. Only objects labelled ``person`` are scored (a scenario may have
posts too), and, as for the detectors, only people hidden by nearer ones by at most 35 %
(:mod:`fuzzyh_batch.detectors.scoring`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fuzzyh_batch.detectors.scoring import MIN_VISIBLE, visible_fraction
from fuzzyh_batch.report.matching import MatchConfig, match_frame
from fuzzyh_batch.types import Rails


@dataclass
class ReachScore:
    frames: int = 0
    rails_frames: int = 0  # frames with rails reported
    found_reach_m: list[float] = field(default_factory=list)  # per frame: distance of the found top (0: none)
    found_error_px: list[float] = field(default_factory=list)  # per frame with rails: mean |u error| of found rows
    far_error_px: list[float] = field(default_factory=list)  # ... on found rows beyond far_m
    extrapolated_error_px: list[float] = field(default_factory=list)  # ... of extrapolated rows (up to the true end)
    on_far: int = 0  # person-frames on the track beyond far_m, detected ...
    on_far_hit: int = 0  # ... and on_track
    on_far_total: int = 0  # all such person-frames in view (detected or not)
    beside: int = 0  # person-frames >= beside_m beside the track, detected ...
    beside_hit: int = 0  # ... and (wrongly) on_track
    frame_ms: list[float] = field(default_factory=list)  # the finder's time per frame

    def reach_fraction(self, metres: float) -> float:
        return float(np.mean(np.asarray(self.found_reach_m) >= metres)) if self.frames else 0.0

    @property
    def on_far_fraction(self) -> float:
        return self.on_far_hit / max(self.on_far, 1)

    @property
    def beside_fraction(self) -> float:
        return self.beside_hit / max(self.beside, 1)

    @property
    def detected_far_fraction(self) -> float:
        return self.on_far / max(self.on_far_total, 1)


def found_top_row(rails: Rails) -> float:
    """The farthest row of the rails that the finder found (not extrapolated)."""
    return float(rails.found_top_row)


def score_reach(
    renderer,
    finder,
    detector,
    frames,
    *,
    frame_of=None,
    far_m: float = 600.0,
    beside_m: float = 4.0,
    error_limit_px: float = 1.0,
    clock=None,
    pitch=None,
) -> ReachScore:
    """Run ``detector`` and ``finder`` over ``frames`` (in order; both keep state) of a
    synthetic recording and score them (see the module docstring). A frame's found rails
    count as reaching a distance only when their mean |u error| beyond ``far_m`` is at most
    ``error_limit_px`` (rails on the wrong edges reach nowhere). ``frame_of`` may alter each
    frame (e.g. invert it); ``clock`` (e.g. ``time.perf_counter``) times the finder. As the
    runner does, each frame's rails are found first and ``pitch`` (a motion meter,
    :class:`fuzzyh_batch.motion.RailPitch`) sets the camera's pitch on them; the detector is
    hinted with them (with the last rails found, in a frame without any)."""
    score = ReachScore()
    gauge_m = renderer.track.gauge_m
    config = MatchConfig()
    last_rails = None
    for i in frames:
        frame = renderer.frame(i)
        if frame_of is not None:
            frame = frame_of(frame)
        t0 = clock() if clock is not None else 0.0
        rails = finder.find(frame)
        if clock is not None:
            score.frame_ms.append((clock() - t0) * 1e3)
        if pitch is not None:
            pitch.frame(frame, rails)
        if rails is not None:
            last_rails = rails
        dets = detector.detect(frame, last_rails)
        score.frames += 1
        truth_rails = renderer.rails(i)
        reach = 0.0
        if rails is not None:
            score.rails_frames += 1
            reach = _found_reach(renderer, i, rails, truth_rails, far_m, error_limit_px, score)
        score.found_reach_m.append(reach)
        _score_people(renderer.truth(i), dets, rails, gauge_m, far_m, beside_m, config, score)
    return score


def _rows_error(rails: Rails, truth: Rails, v: np.ndarray) -> np.ndarray:
    """Mean over both rails of |u error| on rows v where both are known (NaN elsewhere)."""
    gl, gr = rails.u_at(v)
    tl, tr = truth.u_at(v)
    return 0.5 * (np.abs(gl - tl) + np.abs(gr - tr))


def _found_reach(renderer, index, rails, truth, far_m, error_limit_px, score) -> float:
    top = found_top_row(rails)
    lo, hi = max(np.ceil(top), np.ceil(truth.top_row)), min(rails.bottom_row, truth.bottom_row)
    v = np.arange(lo, np.floor(hi) + 1)
    err = _rows_error(rails, truth, v)
    ok = np.isfinite(err)
    score.found_error_px.append(float(err[ok].mean()) if ok.any() else float("nan"))
    far_row = _row_at(renderer, index, truth, far_m)
    far = ok & (v <= far_row)
    score.far_error_px.append(float(err[far].mean()) if far.any() else float("nan"))
    if rails.top_row < top:  # extrapolated rows, where the track really is
        ve = np.arange(max(np.ceil(rails.top_row), np.ceil(truth.top_row)), min(np.floor(top), truth.bottom_row))
        e = _rows_error(rails, truth, ve)
        if np.isfinite(e).any():
            score.extrapolated_error_px.append(float(np.nanmean(e)))
    if far.any() and float(err[far].mean()) > error_limit_px:
        return 0.0
    ul, ur = rails.u_at(top)
    lateral_distance = renderer.backproject([[0.5 * (float(ul) + float(ur)), top]], index=index)[0]
    return float(lateral_distance[1]) if np.isfinite(lateral_distance[1]) else 0.0


def _row_at(renderer, index, truth: Rails, distance_m: float) -> float:
    """Image row of the track centre at a distance (the truth rails' frame)."""
    uv = renderer.project([[0.0, distance_m, 0.0]], index=index)[0]
    return float(uv[1]) if np.isfinite(uv[1]) else -np.inf


def _score_people(truth, dets, rails, gauge_m, far_m, beside_m, config, score) -> None:
    people = [t for t in truth if t.label == "person" and not t.occluded]
    if not people:
        return
    seen = visible_fraction(people) >= MIN_VISIBLE
    people = [t for t, ok in zip(people, seen) if ok]
    if not people:
        return
    true_xyxy = np.array([t.box for t in people], dtype=np.float64)
    true_foot = np.array([t.foot for t in people], dtype=np.float64)
    lateral = np.abs(np.array([t.lateral_m for t in people]))
    distance = np.array([t.distance_m for t in people])
    on_far = (lateral <= gauge_m / 2) & (distance > far_m)
    beside = lateral >= beside_m
    score.on_far_total += int(on_far.sum())
    if not len(dets):
        return
    pairs = match_frame(dets.xyxy, dets.foot_points, true_xyxy, true_foot, config)
    if not pairs:
        return
    d_idx = np.array([p[0] for p in pairs])
    t_idx = np.array([p[1] for p in pairs])
    if rails is None:
        flags = np.zeros(len(pairs), dtype=bool)
    else:
        foot = dets.foot_points[d_idx]
        flags = rails.contains(foot[:, 0], foot[:, 1])
    score.on_far += int(on_far[t_idx].sum())
    score.on_far_hit += int((on_far[t_idx] & flags).sum())
    score.beside += int(beside[t_idx].sum())
    score.beside_hit += int((beside[t_idx] & flags).sum())
