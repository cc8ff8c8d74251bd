"""The ``ground`` tracker: objects followed in the track's ground plane, distances smoothed offline.

Per frame (see docs/tracking.md for the method and its parameters):

1. every foot point goes through the calibration to the ground plane, (x across, y along the
   track) in metres, with the frame's camera pitch compensated (``compensated_foot_points``);
   its measurement covariance is the pixel uncertainty of the foot point propagated through the
   homography (``R = J diag(su^2, sv^2) J^T``), so a far object's along-track uncertainty grows
   with the square of its distance as its foot row's metres per pixel do (on a curve the plane
   is the calibration's ground plane, ``H_inv`` as it is: people walk on it). Without a
   calibration, the foot point in pixels, with the model's metres scaled to pixels by the
   object's box height;
2. every track's constant-velocity Kalman state (x, y, vx, vy) is predicted to the frame's time;
3. detections are assigned to tracks by ``scipy.optimize.linear_sum_assignment`` on the
   negative log-likelihood of each pairing (squared Mahalanobis distance plus log det S),
   pairs beyond the chi-square gate or of different labels excluded; confirmed tracks choose
   first, then tentative ones (when the allowed pairs already form a matching, they are the
   optimal assignment and the solver is not called);
4. matched tracks are updated; a track is confirmed after ``confirm_hits`` hits and kept
   without detections (behind a nearer person, a post) for ``max_age_s``; every other
   detection starts a tentative track.

Each hit is kept as a few numbers (frame, time, index in the frame, on-track flag, each
estimator's distance): no image, no per-frame object. At the end of the recording
:meth:`GroundTracker.finish` smooths each confirmed track's distances
(:mod:`fuzzyh_batch.trackers.smoothing`).
"""

from __future__ import annotations

import math
import statistics

import numpy as np
from scipy.optimize import linear_sum_assignment

from fuzzyh_batch.calibration.calibration import HORIZON_MARGIN_PX
from fuzzyh_batch.errors import StageError
from fuzzyh_batch.estimators.ground import cached_calibration
from fuzzyh_batch.trackers.buffers import ColumnBuffer
from fuzzyh_batch.trackers.params import GroundTrackerParams
from fuzzyh_batch.trackers.smoothing import smooth_distances
from fuzzyh_batch.types import FrameResult, RecordingInfo, Track, Tracks, compensated_foot_points

STAGE = "tracker (ground)"
SHIFT_AGREEMENT_PX = 1.5  # votes for the frame's row shift within this of each other agree
MAD_TO_SIGMA = 1.4826
# rows of a frame's measurement array (see GroundTracker._measure): (x, y, r00, r01, r11) as
# measured, the same for association, the pixels-per-metre scale
MEASURED, ASSOCIATION, SCALE = slice(0, 5), slice(5, 10), 10


class GroundTracker:
    """See the module docstring. The live tracks' Kalman states are arrays with the track as
    the last axis (x: (4, T), P: (4, 4, T); a measurement's z: (2, N), R: (2, 2, N)), so that
    every entry is a contiguous row and each step a few whole-row numpy calls; their
    bookkeeping (ids, hits, misses, last hit) plain lists: with ten-odd tracks a Python list
    operation costs a fraction of a numpy call."""

    def __init__(self, params: GroundTrackerParams):
        self.params = params
        self.matrix = None
        self._to_ideal = None  # undistortion of foot points, when the calibration's camera model has one
        if params.calibration is not None:
            calibration = cached_calibration(params.calibration)
            self.matrix = calibration.matrix(params.matrix)
            if getattr(calibration, "corrects_distortion", False):
                self._to_ideal = calibration.to_ideal
        su, sv = params.foot_sigma_px
        self._pixel_var = (su * su, sv * sv)
        self._q = params.accel_mps2**2
        self._q_dt = None  # the time step of the process noise _q_step
        self._q_step = None
        su_vote = max(2.0, 3.0 * su)  # a track votes the row offsets of the detections in its column
        self._vote_window = np.array([su_vote, params.pitch_shift_px])[:, None, None]
        if self.matrix is not None:
            h_inv, h = np.asarray(self.matrix.H_inv, dtype=np.float64), np.asarray(self.matrix.H, dtype=np.float64)
            self._h_inv = h_inv.tolist()  # image -> plane, for Python floats
            self._h_xy, self._h_1 = h[:, :2].copy(), h[:, 2:].copy()  # plane -> image
            horizon = self.matrix.H_inv[2]
            self._front = self.matrix.front_sign
            self._horizon_margin = HORIZON_MARGIN_PX * math.hypot(horizon[0], horizon[1])
        self._estimators: list[str] = []
        self._closing_from: str | None = None
        # live tracks
        self._x = np.zeros((4, 0))  # (x, y, vx, vy) per track
        self._p = np.zeros((4, 4, 0))
        self._scale = np.zeros(0)  # pixels per metre (1 on the ground plane)
        self._uid: list[int] = []  # internal id of every track ever started
        self._public: list[int] = []  # confirmed id, -1 while tentative
        self._hits: list[int] = []
        self._misses: list[int] = []
        self._last_hit: list[float] = []
        self._label = np.zeros(0, dtype=object)  # (an array: compared with the detections' labels)
        self._time: float | None = None
        self._next_uid = 0
        self._next_id = 1
        self._confirmed: dict[int, int] = {}  # uid -> public id
        self._labels: dict[int, str] = {}  # uid -> label (association keeps labels apart)
        self._kinds: set = set()  # every label seen
        self._buffer: ColumnBuffer | None = None

    # -- the stage protocol ------------------------------------------------------------------
    def open(self, recording: RecordingInfo) -> None:
        self._estimators = list(recording.estimator_names)
        wanted = self.params.closing_speed_from
        if wanted is not None and self._estimators and wanted not in self._estimators:
            raise StageError(
                f"{STAGE}: key 'closing_speed_from': {wanted!r} is not an estimator of the pipeline ({', '.join(self._estimators)})"
            )
        self._closing_from = wanted if wanted is not None else (self._estimators[0] if self._estimators else None)

    def update(self, result: FrameResult) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):  # once a frame: tracks predicted onto the horizon, degenerate covariances
            return self._update(result)

    def _update(self, result: FrameResult) -> np.ndarray:
        dets = result.detections
        n = len(dets)
        t = result.frame.timestamp_ns * 1e-9
        self._predict(t)
        live = len(self._uid)
        if n == 0:
            self._age((), t)
            return np.zeros(0, dtype=np.int64)
        feet = compensated_foot_points(dets, result.rails)
        if self._to_ideal is not None:  # the matrices map the undistorted image (as the estimators do)
            feet = self._to_ideal(feet)
        shift, row_sigma = None, 0.0
        if self.params.pitch_shift_px > 0 and live:
            shift, row_sigma = self._frame_shift(feet)
        # the frame's common shift is removed for association only: the tracks are updated with
        # the foot points as measured, so that nothing lets them drift with the shifts
        meas, ok = self._measure(feet, dets.xyxy, shift, row_sigma)
        track_of = [-1] * n  # row of the live track each detection joined
        ids, uid_of = [-1] * n, [-1] * n
        joined: list[int] = []
        if live:
            allowed, cost = self._cost(meas[ASSOCIATION], dets.label)
            public = self._public
            tentative = [row for row in range(live) if public[row] < 0]
            if not tentative:
                self._assign(allowed, cost, range(live), range(n), track_of)
            else:  # confirmed tracks choose first, tentative ones take what is left
                self._assign(allowed, cost, [row for row in range(live) if public[row] >= 0], range(n), track_of)
                self._assign(allowed, cost, tentative, [j for j in range(n) if track_of[j] < 0], track_of)
            joined = [j for j in range(n) if track_of[j] >= 0]
            rows = [track_of[j] for j in joined]
            if joined:
                if len(joined) == live:  # every track seen: measurements in the tracks' order, no gather
                    by_track = [0] * live
                    for j, row in zip(joined, rows):
                        by_track[row] = j
                    self._correct(slice(None), meas[MEASURED, by_track])
                else:
                    self._correct(rows, meas[MEASURED, joined])
                if self.matrix is None:
                    self._scale[rows] = meas[SCALE, joined]
                hits, misses, last_hit = self._hits, self._misses, self._last_hit
                for row in rows:
                    hits[row] += 1
                    misses[row] = 0
                    last_hit[row] = t
                if tentative:
                    self._confirm(rows)
                uid = self._uid
                for j, row in zip(joined, rows):
                    ids[j], uid_of[j] = public[row], uid[row]
            self._age(rows, t)
        new = [j for j in range(n) if track_of[j] < 0 and ok[j]]
        if new:
            if len(joined):
                new = self._not_split(dets.xyxy, new, ids)
            if new:
                first = len(self._uid)  # the new tracks' rows: first, first + 1, ...
                started = self._start(meas[MEASURED, new], meas[SCALE, new], dets.label[new], t)
                for j, u in zip(new, started):
                    uid_of[j] = u
                if self.params.confirm_hits <= 1:
                    self._confirm(range(first, first + len(new)))
                    for j, row in zip(new, range(first, first + len(new))):
                        ids[j] = self._public[row]
        self._record(result, uid_of, len(joined) + len(new))
        return np.array(ids, dtype=np.int64)

    @staticmethod
    def _not_split(xyxy: np.ndarray, new: list[int], ids: list[int]) -> list[int]:
        """The unpaired detections that may start a track: not those whose box touches the box
        a confirmed track took this frame (a detector's second box on one person, e.g. the
        head apart from the legs, would start a false track on the same line of sight)."""
        taken = xyxy[[j for j, i in enumerate(ids) if i >= 0]]
        if not len(taken):
            return new
        box = xyxy[new]
        touch = (
            (box[:, None, 0] <= taken[None, :, 2] + 1.0) & (taken[None, :, 0] <= box[:, None, 2] + 1.0)
            & (box[:, None, 1] <= taken[None, :, 3] + 1.0) & (taken[None, :, 1] <= box[:, None, 3] + 1.0)
        ).any(axis=1).tolist()  # fmt: skip
        return [j for j, hit in zip(new, touch) if not hit]

    @staticmethod
    def _assign(allowed: np.ndarray, cost: np.ndarray, rows, columns, track_of: list[int]) -> None:
        """Optimal assignment of ``rows`` (tracks) to ``columns`` (detections) on ``cost``
        where ``allowed`` (0 elsewhere); ``track_of[detection]`` gets the track of each pair
        with a negative cost. When the allowed pairs already form a matching (no track or
        detection in two: the common frame), they are the optimal assignment's negative pairs
        (any assignment leaving one out costs more) and need no solver."""
        if not len(rows) or not len(columns):
            return
        whole = len(rows) == allowed.shape[0] and len(columns) == allowed.shape[1]
        sub = allowed if whole else allowed[np.ix_(rows, columns)]
        ti, di = sub.nonzero()
        pairs = list(zip(ti.tolist(), di.tolist()))
        if len({i for i, _ in pairs}) < len(pairs) or len({j for _, j in pairs}) < len(pairs):
            sub_cost = np.zeros(sub.shape)
            np.copyto(sub_cost, cost if whole else cost[np.ix_(rows, columns)], where=sub)
            ti, di = linear_sum_assignment(sub_cost)
            allowed_pairs = set(pairs)  # (every allowed pair has a negative cost)
            pairs = [pair for pair in zip(ti.tolist(), di.tolist()) if pair in allowed_pairs]
        for i, j in pairs:
            track_of[columns[j]] = rows[i]

    def finish(self) -> Tracks:
        """Every confirmed track, its hits in time order, each estimator's distances smoothed."""
        out: list[Track] = []
        buf = self._buffer
        if buf is not None and buf.size and self._confirmed:
            cols = buf.columns()
            order = np.argsort(cols["uid"], kind="stable")  # hits arrive in time order: stable keeps it
            uid = cols["uid"][order]
            starts = np.flatnonzero(np.r_[True, uid[1:] != uid[:-1]])
            ends = np.r_[starts[1:], len(uid)]
            smoothing = self.params.smoothing
            for s, e in zip(starts, ends):
                public = self._confirmed.get(int(uid[s]))
                if public is None:
                    continue
                take = order[s:e]
                t_ns = cols["timestamp_ns"][take]
                track = Track(
                    id=public,
                    label=self._labels[int(uid[s])],
                    frame=cols["frame"][take].astype(np.int64), timestamp_ns=t_ns,
                    detection=cols["detection"][take].astype(np.int64),
                    on_track=cols["on_track"][take],
                )  # fmt: skip
                t_s = (t_ns - t_ns[0]) * 1e-9
                for j, name in enumerate(self._estimators):
                    raw = cols["distance"][take, j].astype(np.float64)
                    track.distance[name] = raw
                    if smoothing.enabled:
                        sm = smooth_distances(t_s, raw, smoothing)
                        track.smoothed[name], track.rate_mps[name], track.rate_std_mps[name] = sm.distance, sm.rate, sm.rate_std_last
                    else:
                        track.smoothed[name], track.rate_mps[name] = raw.copy(), np.full(len(raw), np.nan)
                        track.rate_std_mps[name] = math.nan
                out.append(track)
        out.sort(key=lambda tr: tr.id)
        return Tracks(out, self._estimators, self._closing_from)

    # -- measurement ---------------------------------------------------------------------------
    def _frame_shift(self, feet: np.ndarray) -> tuple[float | None, float]:
        """The row shift common to this frame's detections (the camera pitched), from the
        confirmed tracks seen in the last frame: each votes the row differences between its
        predicted foot point and the detections in its column; the shift most tracks agree on
        (within 1.5 px) is the median of their votes, and the spread of those votes the
        frame's remaining row uncertainty. None unless two tracks and half of those with a
        vote agree (one track cannot tell its own motion from the camera's). A handful of
        numbers: past the (tracks, detections) differences, Python lists beat numpy calls."""
        seen = [row for row, (public, misses) in enumerate(zip(self._public, self._misses)) if public >= 0 and misses == 0]
        if len(seen) < 2:
            return None, 0.0
        xy = self._x[:2] if len(seen) == len(self._uid) else self._x[:2, seen]
        if self.matrix is None:
            predicted = xy
        else:
            hom = self._h_xy @ xy + self._h_1
            predicted = hom[:2] / hom[2]
        diff = feet.T[:, None, :] - predicted[:, :, None]  # ((du, dv), tracks, detections)
        near = np.abs(diff) <= self._vote_window
        voter, which = (near[0] & near[1]).nonzero()  # voter ascending
        if len(voter) < 2:
            return None, 0.0
        voters = voter.tolist()
        tracks_voting = len(set(voters))
        if tracks_voting < 2:
            return None, 0.0
        votes = diff[1][voter, which].tolist()
        support = self._support(votes, voters)
        keys = [(-k, abs(v)) for k, v in zip(support, votes)]
        best = keys.index(min(keys))  # the most support, then the smallest shift; ties: the first
        if support[best] < max(2, (tracks_voting + 1) // 2):
            return None, 0.0
        mode = votes[best]
        # one vote per agreeing track: its closest to the mode (ties: the first)
        closest: dict[int, tuple[float, float]] = {}
        for tr, w in zip(voters, votes):
            off = abs(w - mode)
            if off <= SHIFT_AGREEMENT_PX and (tr not in closest or off < closest[tr][0]):
                closest[tr] = (off, w)
        chosen = [w for _, w in closest.values()]
        shift = statistics.median(chosen)
        su, sv = self.params.foot_sigma_px
        spread = MAD_TO_SIGMA * statistics.median([abs(c - shift) for c in chosen]) if len(chosen) >= 3 else su
        return shift, min(sv, max(su, spread))

    @staticmethod
    def _support(votes: list[float], voters: list[int]) -> list[int]:
        """Support of each vote: how many tracks have a vote within SHIFT_AGREEMENT_PX of it
        (the votes in ascending order, a window sliding over them, the tracks in it counted)."""
        order = sorted(range(len(votes)), key=votes.__getitem__)
        ascending = [votes[k] for k in order]
        in_window: dict[int, int] = {}  # track -> its votes in the window
        support = [0] * len(votes)
        low = high = 0
        for k, vote in zip(order, ascending):
            while high < len(ascending) and ascending[high] - vote <= SHIFT_AGREEMENT_PX:
                track = voters[order[high]]
                in_window[track] = in_window.get(track, 0) + 1
                high += 1
            while vote - ascending[low] > SHIFT_AGREEMENT_PX:
                track = voters[order[low]]
                in_window[track] -= 1
                if not in_window[track]:
                    del in_window[track]
                low += 1
            support[k] = len(in_window)
        return support

    def _measure(self, feet: np.ndarray, xyxy: np.ndarray, shift: float | None, row_sigma: float) -> tuple[np.ndarray, list[bool]]:
        """The measurements of foot points as one (11, N) array, whether each is usable (in
        front of the camera, clear of the horizon; finite). Rows ``MEASURED``: ground-plane
        position (x, y) and covariance R (r00, r01, r11); rows ``ASSOCIATION``: the same for
        association, with the frame's row shift removed and the frame's remaining row
        uncertainty instead of the pixel's (the measured ones when there is no shift; NaN
        where not usable, so that no pair with it passes the gate); row ``SCALE``: pixels per
        metre (1 on the ground plane). The column's variance cu is the pixel's, and for a box
        wider than one object can be at its place (people merged in the image as one passes
        another) half the excess squared as well, so that the merged box barely moves a track
        across: its velocity survives the crossing. A handful of detections: per-detection
        arithmetic on Python floats costs less than the numpy calls for it, and one array is
        made at the end."""
        su2, sv2 = self._pixel_var
        rs2 = row_sigma * row_sigma if shift is not None else sv2
        shift = shift if shift is not None else 0.0
        width_m = self.params.object_width_m
        out = []
        ok = []
        if self.matrix is None:  # pixels: R = diag(su^2, sv^2), the model's metres scaled by the box height
            height_m = self.params.object_height_m
            for (u, v), (x1, y1, x2, y2) in zip(feet.tolist(), xyxy.tolist()):
                scale = max(y2 - y1, 1.0) / height_m
                excess = (x2 - x1) - width_m * scale
                cu = su2 + 0.25 * excess * excess if excess > 0 else su2
                out.append((u, v, cu, 0.0, sv2, u, v - shift, cu, 0.0, rs2, scale))
                ok.append(math.isfinite(u) and math.isfinite(v))
            return np.array(out).T, ok
        (a, b, c), (d, e, f), (g, h, i) = self._h_inv
        front, margin, nan = self._front, self._horizon_margin, math.nan
        unusable = (nan,) * 10 + (1.0,)
        for (u, v), (x1, _, x2, _) in zip(feet.tolist(), xyxy.tolist()):
            w = g * u + h * v + i
            if not front * w > margin:  # at or above the horizon (or NaN): no ground position
                out.append(unusable)
                ok.append(False)
                continue
            x = (a * u + b * v + c) / w
            y = (d * u + e * v + f) / w
            if not y > 0:
                out.append(unusable)
                ok.append(False)
                continue
            # Jacobian d(x, y) / d(u, v), and R = J diag(su^2, sv^2) J^T
            jxu, jxv = (a - x * g) / w, (b - x * h) / w
            jyu, jyv = (d - y * g) / w, (e - y * h) / w
            excess = (x2 - x1) - (width_m / abs(jxu) if jxu else math.inf)
            cu = su2 + 0.25 * excess * excess if excess > 0 else su2
            r00 = jxu * jxu * cu + jxv * jxv * sv2
            r01 = jxu * jyu * cu + jxv * jyv * sv2
            r11 = jyu * jyu * cu + jyv * jyv * sv2
            ok.append(True)
            # the shifted foot point (v - shift), with the frame's row variance through the same J
            vs = v - shift
            ws = g * u + h * vs + i
            xs = ys = nan
            if front * ws > margin:
                ys = (d * u + e * vs + f) / ws
                xs = (a * u + b * vs + c) / ws if ys > 0 else nan
            out.append((
                x, y, r00, r01, r11,
                xs, ys, jxu * jxu * cu + jxv * jxv * rs2, jxu * jyu * cu + jxv * jyv * rs2, jyu * jyu * cu + jyv * jyv * rs2,
                1.0,
            ))  # fmt: skip
        return np.array(out).T, ok

    # -- Kalman filter -------------------------------------------------------------------------
    def _predict(self, t: float) -> None:
        if self._time is None or not len(self._uid):
            self._time = t if self._time is None else max(self._time, t)
            return
        dt = t - self._time
        if dt <= 0:
            return
        self._time = t
        x, p = self._x, self._p
        x[:2] += dt * x[2:]  # F x, F = [[I, dt I], [0, I]]
        p[:2] += dt * p[2:]  # F P
        p[:, :2] += dt * p[:, 2:]  # (F P) F^T
        if dt != self._q_dt:  # the process noise of a step of dt (the same every frame at a fixed rate)
            a, b, c = self._q * dt**3 / 3.0, self._q * dt**2 / 2.0, self._q * dt
            self._q_step = np.array([[a, 0, b, 0], [0, a, 0, b], [b, 0, c, 0], [0, b, 0, c]])[:, :, None]
            self._q_dt = dt
        if self.matrix is None:  # pixels: the model's metres scaled per track
            p += self._scale**2 * self._q_step
        else:
            p += self._q_step

    def _cost(self, measured: np.ndarray, labels) -> tuple[np.ndarray, np.ndarray]:
        """(T, N) cost of each track-detection pair against leaving both unpaired: the squared
        Mahalanobis distance plus ln(det S / det R) (how much the track's own uncertainty
        widens the detection's: a coasting track pays for its spread, the same everywhere
        along the track because both determinants scale alike with distance), less the gate;
        and which pairs the gate and the labels allow (only negative pairs are worth making, so
        the optimal assignment never pairs a track with a poor detection just to pair more)."""
        p, x = self._p, self._x
        zx, zy, r00, r01, r11 = measured  # (N,) each; NaN position where not usable
        s00 = p[0, 0][:, None] + r00
        s01 = p[0, 1][:, None] + r01
        s11 = p[1, 1][:, None] + r11
        det = s00 * s11 - s01 * s01
        dx = zx - x[0][:, None]
        dy = zy - x[1][:, None]
        d2 = (dx * dx * s11 - 2.0 * dx * dy * s01 + dy * dy * s00) / det
        gate = self.params.gate
        cost = d2 + np.log(det / (r00 * r11 - r01 * r01)) - gate
        allowed = (d2 <= gate) & (det > 0) & (cost < 0)
        kinds = set(labels.tolist())
        if len(kinds) > 1 or kinds != self._kinds:  # (with one label ever seen, every pair has it)
            allowed &= self._label[:, None] == labels[None, :]
        self._kinds |= kinds
        return allowed, cost

    def _correct(self, rows, measured: np.ndarray) -> None:
        """Kalman update of the tracks ``rows`` (a list, or a slice of all) with their
        measurements (rows x, y, r00, r01, r11; a column each)."""
        x, p = self._x[:, rows], self._p[:, :, rows]
        zx, zy, r00, r01, r11 = measured
        s00, s01, s11 = p[0, 0] + r00, p[0, 1] + r01, p[1, 1] + r11
        det = s00 * s11 - s01 * s01
        p0, p1 = p[:, 0], p[:, 1]
        gain0 = (p0 * s11 - p1 * s01) / det  # K = P H^T S^-1, its two columns (4, M)
        gain1 = (p1 * s00 - p0 * s01) / det
        dz0, dz1 = zx - x[0], zy - x[1]
        x += gain0 * dz0 + gain1 * dz1
        p -= gain0[:, None] * p[0] + gain1[:, None] * p[1]  # P -= K H P
        if not isinstance(rows, slice):
            self._x[:, rows], self._p[:, :, rows] = x, p

    # -- track management ----------------------------------------------------------------------
    def _age(self, matched_rows, t: float) -> None:
        """Count misses of the tracks not among ``matched_rows``; drop tentative tracks missed
        too often, confirmed ones unseen for longer than ``max_age_s``, and tracks that went
        behind the camera."""
        live = len(self._uid)
        if not live:
            return
        if len(matched_rows) == live:  # the common frame: every track seen, nothing to drop
            return
        matched = set(matched_rows)
        params, misses, public, last_hit = self.params, self._misses, self._public, self._last_hit
        drop = []
        for row in range(live):
            if row not in matched:
                misses[row] += 1
            if public[row] < 0:
                drop.append(misses[row] >= params.tentative_misses)
            else:
                drop.append(t - last_hit[row] > params.max_age_s)
        if self.matrix is not None:
            drop = [d or y <= 0 for d, y in zip(drop, self._x[1].tolist())]
        if True in drop:
            keep = [row for row, d in enumerate(drop) if not d]
            self._x, self._p, self._scale, self._label = self._x[:, keep], self._p[:, :, keep], self._scale[keep], self._label[keep]
            for name in ("_uid", "_public", "_hits", "_misses", "_last_hit"):
                column = getattr(self, name)
                setattr(self, name, [column[row] for row in keep])

    def _start(self, measured: np.ndarray, scale: np.ndarray, labels, t: float) -> list[int]:
        """Tentative tracks at the measurements (rows x, y, r00, r01, r11; a column each),
        at rest with the initial speed uncertainty; their uids."""
        m = measured.shape[1]
        uid = np.arange(self._next_uid, self._next_uid + m, dtype=np.int64)
        self._next_uid += m
        x = np.zeros((4, m))
        x[:2] = measured[:2]
        p = np.zeros((4, 4, m))
        p[0, 0], p[0, 1], p[1, 0], p[1, 1] = measured[2], measured[3], measured[3], measured[4]
        sx, sy = self.params.initial_speed_mps
        p[2, 2] = (sx * scale) ** 2
        p[3, 3] = (sy * scale) ** 2
        self._x, self._p = np.concatenate([self._x, x], axis=1), np.concatenate([self._p, p], axis=2)
        self._scale = np.concatenate([self._scale, scale])
        uid = uid.tolist()
        self._uid += uid
        self._public += [-1] * m
        self._hits += [1] * m
        self._misses += [0] * m
        self._last_hit += [t] * m
        self._label = np.concatenate([self._label, np.asarray(labels, dtype=object)])
        self._labels.update(zip(uid, (str(lb) for lb in labels)))
        if self._time is None:
            self._time = t
        return uid

    def _confirm(self, rows) -> None:
        """Give the tentative tracks among ``rows`` with enough hits their ids."""
        public, hits, needed = self._public, self._hits, self.params.confirm_hits
        for row in rows:
            if public[row] < 0 and hits[row] >= needed:
                public[row] = self._next_id
                self._confirmed[self._uid[row]] = self._next_id
                self._next_id += 1

    def _record(self, result: FrameResult, uid_of: list[int], count: int) -> None:
        """Keep each hit (a detection that joined or started a track: ``count`` of them) as a
        few numbers, for the smoothing at the end."""
        if not count:
            return
        everyone = count == len(uid_of)  # the common frame: no selection
        rows = None if everyone else [j for j, u in enumerate(uid_of) if u >= 0]
        buf = self._buffer
        if buf is None:
            buf = self._buffer = ColumnBuffer(
                uid=np.int32, frame=np.int32, timestamp_ns=np.int64, detection=np.int32, on_track=np.int8,
                distance=(np.float64, len(self._estimators)),
            )  # fmt: skip
        at = buf.extend(count)
        cols = buf.data
        cols["uid"][at] = uid_of if everyone else [uid_of[j] for j in rows]
        cols["frame"][at] = result.frame.index
        cols["timestamp_ns"][at] = result.frame.timestamp_ns
        cols["detection"][at] = range(count) if everyone else rows
        on_track = result.on_track
        cols["on_track"][at] = -1 if on_track is None else (on_track if everyone else on_track[rows])
        distance = cols["distance"]
        estimates = result.estimates
        for j, name in enumerate(self._estimators):
            metres = estimates[name].metres
            distance[at, j] = metres if everyone else metres[rows]
