"""The ``ground`` tracker: objects followed in the track's ground plane, distances smoothed offline.

Per frame (see docs/tracking.md for the method and its parameters):

1. every foot point goes through the calibration to the ground plane, (x across, y along the
   track) in metres, with the frame's camera pitch compensated (``compensated_foot_points``);
   its measurement covariance is the pixel uncertainty of the foot point propagated through the
   homography (``R = J diag(su^2, sv^2) J^T``), so a far object's along-track uncertainty grows
   with the square of its distance as its foot row's metres per pixel do. Without a
   calibration, the foot point in pixels, with the model's metres scaled to pixels by the
   object's box height;
2. every track's constant-velocity Kalman state (x, y, vx, vy) is predicted to the frame's time;
3. detections are assigned to tracks by ``scipy.optimize.linear_sum_assignment`` on the
   negative log-likelihood of each pairing (squared Mahalanobis distance plus log det S),
   pairs beyond the chi-square gate or of different labels excluded; confirmed tracks choose
   first, then tentative ones;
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


class GroundTracker:
    """See the module docstring. State of the live tracks as arrays (T rows)."""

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
        self._f = np.eye(4)  # transition and process noise of the last step, filled in place
        self._q_unit = np.zeros((4, 4))
        self._ones = np.ones(64)
        self._range = np.arange(64)
        if self.matrix is not None:
            self._h_inv = self.matrix.H_inv.tolist()
            self._h = self.matrix.H.tolist()
            horizon = self.matrix.H_inv[2]
            self._front = self.matrix.front_sign
            self._horizon_margin = HORIZON_MARGIN_PX * math.hypot(horizon[0], horizon[1])
        self._estimators: list[str] = []
        self._closing_from: str | None = None
        # live tracks
        self._x = np.zeros((0, 4))
        self._p = np.zeros((0, 4, 4))
        self._scale = np.zeros(0)  # pixels per metre (1 on the ground plane)
        self._uid = np.zeros(0, dtype=np.int64)  # internal id of every track ever started
        self._public = np.zeros(0, dtype=np.int64)  # confirmed id, -1 while tentative
        self._hits = np.zeros(0, dtype=np.int64)
        self._misses = np.zeros(0, dtype=np.int64)
        self._last_hit = np.zeros(0)
        self._label = np.zeros(0, dtype=object)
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
        with np.errstate(divide="ignore", invalid="ignore"):  # once a frame: foot points on the horizon
            return self._update(result)

    def _update(self, result: FrameResult) -> np.ndarray:
        dets = result.detections
        n = len(dets)
        t = result.frame.timestamp_ns * 1e-9
        self._predict(t)
        ids = np.full(n, -1, dtype=np.int64)
        live = len(self._x)
        if n == 0:
            self._age(np.zeros(live, dtype=bool), t)
            return ids
        feet = compensated_foot_points(dets, result.rails)
        if self._to_ideal is not None:  # the matrices map the undistorted image (as the estimators do)
            feet = self._to_ideal(feet)
        shift = None
        if self.params.pitch_shift_px > 0 and live:
            shift, row_sigma = self._frame_shift(feet)
        z, r00, r01, r11, ok, scale, row_jacobian = self._measure(feet.copy(), dets, self._pixel_var[1])
        track_of = np.full(n, -1, dtype=np.int64)  # row of the live track each detection joined
        uid_of = np.full(n, -1, dtype=np.int64)
        if live:
            if shift is None:
                cost = self._cost(z, r00, r01, r11, ok, dets.label)
            else:
                # the frame's common shift removed for association only: the tracks are updated
                # with the foot points as measured, so nothing lets them drift with the shifts
                feet[:, 1] -= shift
                zc, okc = self._to_ground(feet)
                # the covariance with the frame's remaining row uncertainty instead of the
                # pixel's, through the Jacobian at the measured point (the shift is a few px)
                jxv, jyv = row_jacobian if row_jacobian is not None else (0.0, 1.0)  # pixels: v itself
                extra = row_sigma * row_sigma - self._pixel_var[1]
                c00, c01, c11 = r00 + jxv * jxv * extra, r01 + jxv * jyv * extra, r11 + jyv * jyv * extra
                cost = self._cost(zc, c00, c01, c11, okc & ok, dets.label)
            public = self._public
            tentative = public < 0
            if not tentative.any():
                self._assign(cost, self._rows(live), self._rows(n), track_of)
            else:  # confirmed tracks choose first, tentative ones take what is left
                self._assign(cost, np.nonzero(~tentative)[0], self._rows(n), track_of)
                self._assign(cost, np.nonzero(tentative)[0], np.nonzero(track_of < 0)[0], track_of)
            joined = np.nonzero(track_of >= 0)[0]
            matched = np.zeros(live, dtype=bool)
            if len(joined):
                rows = track_of[joined]
                self._correct(rows, z[joined], r00[joined], r01[joined], r11[joined])
                if self.matrix is None:
                    self._scale[rows] = scale[joined]
                matched[rows] = True
                self._hits[rows] += 1
                self._misses[rows] = 0
                self._last_hit[rows] = t
                if tentative.any():
                    self._confirm(rows)
                ids[joined] = public[rows]
                uid_of[joined] = self._uid[rows]
            self._age(matched, t)
        new = np.nonzero((track_of < 0) & ok)[0]
        if len(new) and (ids >= 0).any():
            new = self._not_split(dets.xyxy, new, ids)
        if len(new):
            uid_of[new] = self._start(z[new], r00[new], r01[new], r11[new], scale[new], dets.label[new], t)
            if self.params.confirm_hits <= 1:
                self._confirm(self._rows(len(self._x))[-len(new) :])
                ids[new] = self._public[-len(new) :]
        rows = np.nonzero(uid_of >= 0)[0]
        if len(rows):
            self._record(result, rows, uid_of[rows])
        return ids

    @staticmethod
    def _not_split(xyxy: np.ndarray, new: np.ndarray, ids: np.ndarray) -> np.ndarray:
        """The unpaired detections that may start a track: not those whose box touches the box
        a confirmed track took this frame (a detector's second box on one person, e.g. the
        head apart from the legs, would start a false track on the same line of sight)."""
        taken = xyxy[ids >= 0]
        box = xyxy[new]
        touch = (
            (box[:, None, 0] <= taken[None, :, 2] + 1.0) & (taken[None, :, 0] <= box[:, None, 2] + 1.0)
            & (box[:, None, 1] <= taken[None, :, 3] + 1.0) & (taken[None, :, 1] <= box[:, None, 3] + 1.0)
        ).any(axis=1)  # fmt: skip
        return new[~touch]

    def _rows(self, n: int) -> np.ndarray:
        """0..n-1 (cached: the common frame needs it twice)."""
        if len(self._range) < n:
            self._range = np.arange(2 * n)
        return self._range[:n]

    @staticmethod
    def _assign(cost: np.ndarray, rows: np.ndarray, columns: np.ndarray, track_of: np.ndarray) -> None:
        """Optimal assignment of ``rows`` (tracks) to ``columns`` (detections) on ``cost``;
        ``track_of[detection]`` gets the track of each pair the gate allows."""
        if not len(rows) or not len(columns):
            return
        sub = cost[rows][:, columns] if len(columns) < cost.shape[1] else cost[rows]
        ti, di = linear_sum_assignment(sub)
        good = sub[ti, di] < 0
        track_of[columns[di[good]]] = rows[ti[good]]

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
        vote agree (one track cannot tell its own motion from the camera's)."""
        seen = np.nonzero((self._public >= 0) & (self._misses == 0))[0]
        if len(seen) < 2:
            return None, 0.0
        x, y = self._x[seen, 0], self._x[seen, 1]
        if self.matrix is None:
            pu, pv = x, y
        else:
            (a, b, c), (d, e, f), (g, h, i) = self._h
            w = g * x + h * y + i
            pu, pv = (a * x + b * y + c) / w, (d * x + e * y + f) / w
        du = feet[None, :, 0] - pu[:, None]
        dv = feet[None, :, 1] - pv[:, None]
        su, sv = self.params.foot_sigma_px
        near = (np.abs(du) <= max(2.0, 3.0 * su)) & (np.abs(dv) <= self.params.pitch_shift_px)
        voter, which = np.nonzero(near)  # voter ascending (np.nonzero is row-major)
        if len(voter) < 2:
            return None, 0.0
        first = np.empty(len(voter), dtype=bool)
        first[0] = True
        np.not_equal(voter[1:], voter[:-1], out=first[1:])
        tracks_voting = int(first.sum())
        if tracks_voting < 2:
            return None, 0.0
        track = np.cumsum(first) - 1  # each vote's voter as 0..tracks_voting-1
        votes = dv[voter, which]
        close = np.abs(votes[:, None] - votes[None, :]) <= SHIFT_AGREEMENT_PX
        # support of a vote: how many tracks have a vote close to it
        voted = np.zeros((len(votes), tracks_voting), dtype=bool)
        a, b = np.nonzero(close)
        voted[a, track[b]] = True
        support = voted.sum(axis=1)
        best = int(np.lexsort((np.abs(votes), -support))[0])
        if support[best] < max(2, (tracks_voting + 1) // 2):
            return None, 0.0
        # one vote per agreeing track: its closest to the mode
        agree = np.flatnonzero(close[best])
        off = np.abs(votes[agree] - votes[best])
        order = agree[np.lexsort((off, track[agree]))]
        voter_of = track[order]
        keep = np.empty(len(order), dtype=bool)
        keep[0] = True
        np.not_equal(voter_of[1:], voter_of[:-1], out=keep[1:])
        chosen = votes[order[keep]].tolist()  # a handful of numbers: Python's median is faster than numpy's
        shift = statistics.median(chosen)
        spread = MAD_TO_SIGMA * statistics.median([abs(c - shift) for c in chosen]) if len(chosen) >= 3 else su
        return shift, min(sv, max(su, spread))

    def _measure(self, feet: np.ndarray, dets, row_var: float):
        """Ground-plane positions (N, 2) of foot points (``feet`` is overwritten with them),
        their covariances (three (N,) entries), whether each is usable, the pixels-per-metre
        scale of each (1 on the ground plane), and the Jacobian's row terms (d(x, y)/dv,
        None without a calibration)."""
        su2, sv2 = self._pixel_var[0], row_var
        n = len(feet)
        widths = dets.widths
        if self.matrix is None:
            scale = np.maximum(dets.heights, 1.0) / self.params.object_height_m
            su2 = self._column_var(widths, self.params.object_width_m * scale)
            return feet, su2, np.zeros(n), np.full(n, sv2), np.isfinite(feet).all(axis=1), scale, None
        x, y, w, ok = self._project(feet)
        (a, b, _), (d, e, _), (g, h, _) = self._h_inv
        # Jacobian of (x, y) with respect to (u, v)
        jxu, jxv = (a - x * g) / w, (b - x * h) / w
        jyu, jyv = (d - y * g) / w, (e - y * h) / w
        su2 = self._column_var(widths, self.params.object_width_m / np.abs(jxu))
        r00 = jxu * jxu * su2 + jxv * jxv * sv2
        r01 = jxu * jyu * su2 + jxv * jyv * sv2
        r11 = jyu * jyu * su2 + jyv * jyv * sv2
        feet[:, 0], feet[:, 1] = x, y
        return feet, r00, r01, r11, ok, self._unit_scale(n), (jxv, jyv)

    def _to_ground(self, feet: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ground-plane positions of foot points (``feet`` is overwritten) and which are usable."""
        if self.matrix is None:
            return feet, np.isfinite(feet).all(axis=1)
        x, y, _, ok = self._project(feet)
        feet[:, 0], feet[:, 1] = x, y
        return feet, ok

    def _project(self, feet: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(x, y) on the ground plane of foot points through H^-1, the homogeneous coordinate
        w, and whether each is in front of the camera and ahead (the homogeneous coordinate
        has the front side's sign, clear of the horizon; False for NaN too)."""
        (a, b, c), (d, e, f), (g, h, i) = self._h_inv
        u, v = feet[:, 0], feet[:, 1]
        w = g * u + h * v + i
        x = (a * u + b * v + c) / w
        y = (d * u + e * v + f) / w
        return x, y, w, (self._front * w > self._horizon_margin) & (y > 0)

    def _column_var(self, widths: np.ndarray, single_px: np.ndarray) -> np.ndarray:
        """Variance of each foot point's column: the pixel uncertainty, and for a box wider than
        one object can be at its place (people merged in the image as one passes another) half
        the excess as well, so that the merged box barely moves a track across: its velocity
        survives the crossing."""
        excess = np.maximum(widths - single_px, 0.0) * 0.5
        return self._pixel_var[0] + excess * excess

    def _unit_scale(self, n: int) -> np.ndarray:
        if len(self._ones) < n:
            self._ones = np.ones(2 * n)
        return self._ones[:n]

    # -- Kalman filter -------------------------------------------------------------------------
    def _predict(self, t: float) -> None:
        if self._time is None or not len(self._x):
            self._time = t if self._time is None else max(self._time, t)
            return
        dt = t - self._time
        if dt <= 0:
            return
        self._time = t
        f = self._f
        f[0, 2] = f[1, 3] = dt
        self._x = self._x @ f.T
        q = self._q_unit
        a, b, c = self._q * dt**3 / 3.0, self._q * dt**2 / 2.0, self._q * dt
        q[0, 0] = q[1, 1] = a
        q[0, 2] = q[2, 0] = q[1, 3] = q[3, 1] = b
        q[2, 2] = q[3, 3] = c
        p = f @ self._p @ f.T
        if self.matrix is None:  # pixels: the model's metres scaled per track
            p += (self._scale**2)[:, None, None] * q
        else:
            p += q
        self._p = p

    def _cost(self, z, r00, r01, r11, ok, labels) -> np.ndarray:
        """(T, N) cost of each track-detection pair against leaving both unpaired: the squared
        Mahalanobis distance plus ln(det S / det R) (how much the track's own uncertainty
        widens the detection's: a coasting track pays for its spread, the same everywhere
        along the track because both determinants scale alike with distance), less the gate;
        0 for pairs the gate or the labels exclude. Only negative pairs are worth making, so
        the optimal assignment never pairs a track with a poor detection just to pair more."""
        p = self._p
        s00 = p[:, 0, 0][:, None] + r00[None, :]
        s01 = p[:, 0, 1][:, None] + r01[None, :]
        s11 = p[:, 1, 1][:, None] + r11[None, :]
        det = s00 * s11 - s01 * s01
        dx = z[None, :, 0] - self._x[:, 0][:, None]
        dy = z[None, :, 1] - self._x[:, 1][:, None]
        d2 = (dx * dx * s11 - 2.0 * dx * dy * s01 + dy * dy * s00) / det
        gate = self.params.gate
        cost = d2 + np.log(det / (r00 * r11 - r01 * r01)[None, :]) - gate
        allowed = (d2 <= gate) & ok[None, :] & (det > 0) & (cost < 0)
        kinds = set(labels.tolist())
        if len(kinds) > 1 or kinds != self._kinds:  # (with one label ever seen, every pair has it)
            allowed &= self._label[:, None] == labels[None, :]
        self._kinds |= kinds
        return np.where(allowed, cost, 0.0)

    def _correct(self, rows, z, r00, r01, r11) -> None:
        x, p = self._x[rows], self._p[rows]
        s00, s01, s11 = p[:, 0, 0] + r00, p[:, 0, 1] + r01, p[:, 1, 1] + r11
        det = s00 * s11 - s01 * s01
        p0, p1 = p[:, :, 0], p[:, :, 1]
        gain = np.empty((len(rows), 4, 2))
        gain[:, :, 0] = (p0 * s11[:, None] - p1 * s01[:, None]) / det[:, None]
        gain[:, :, 1] = (p1 * s00[:, None] - p0 * s01[:, None]) / det[:, None]
        innovation = z - x[:, :2]
        x += gain[:, :, 0] * innovation[:, 0:1] + gain[:, :, 1] * innovation[:, 1:2]
        p -= gain @ p[:, :2, :]
        self._x[rows], self._p[rows] = x, p

    # -- track management ----------------------------------------------------------------------
    def _age(self, matched: np.ndarray, t: float) -> None:
        """Count misses; drop tentative tracks missed too often, confirmed ones unseen for
        longer than ``max_age_s``, and tracks that went behind the camera."""
        if not len(self._x):
            return
        if matched.all():  # the common frame: every track seen, nothing to drop
            return
        self._misses[~matched] += 1
        tentative = self._public < 0
        drop = (tentative & (self._misses >= self.params.tentative_misses)) | (
            ~tentative & (t - self._last_hit > self.params.max_age_s)
        )
        if self.matrix is not None:
            drop |= self._x[:, 1] <= 0
        if drop.any():
            keep = ~drop
            self._x, self._p, self._scale = self._x[keep], self._p[keep], self._scale[keep]
            self._uid, self._public, self._label = self._uid[keep], self._public[keep], self._label[keep]
            self._hits, self._misses, self._last_hit = self._hits[keep], self._misses[keep], self._last_hit[keep]

    def _start(self, z, r00, r01, r11, scale, labels, t: float) -> np.ndarray:
        m = len(z)
        uid = np.arange(self._next_uid, self._next_uid + m, dtype=np.int64)
        self._next_uid += m
        x = np.zeros((m, 4))
        x[:, :2] = z
        p = np.zeros((m, 4, 4))
        p[:, 0, 0], p[:, 0, 1], p[:, 1, 0], p[:, 1, 1] = r00, r01, r01, r11
        sx, sy = self.params.initial_speed_mps
        p[:, 2, 2] = (sx * scale) ** 2
        p[:, 3, 3] = (sy * scale) ** 2
        self._x, self._p = np.concatenate([self._x, x]), np.concatenate([self._p, p])
        self._scale = np.concatenate([self._scale, scale])
        self._uid = np.concatenate([self._uid, uid])
        self._public = np.concatenate([self._public, np.full(m, -1, dtype=np.int64)])
        self._hits = np.concatenate([self._hits, np.ones(m, dtype=np.int64)])
        self._misses = np.concatenate([self._misses, np.zeros(m, dtype=np.int64)])
        self._last_hit = np.concatenate([self._last_hit, np.full(m, t)])
        self._label = np.concatenate([self._label, np.asarray(labels, dtype=object)])
        self._labels.update(zip(uid.tolist(), (str(lb) for lb in labels)))
        if self._time is None:
            self._time = t
        return uid

    def _confirm(self, rows: np.ndarray) -> None:
        """Give the tentative tracks among ``rows`` with enough hits their ids."""
        due = rows[(self._public[rows] < 0) & (self._hits[rows] >= self.params.confirm_hits)]
        for row in due.tolist():
            self._public[row] = self._next_id
            self._confirmed[int(self._uid[row])] = self._next_id
            self._next_id += 1

    def _record(self, result: FrameResult, rows: np.ndarray, uid: np.ndarray) -> None:
        """Keep each hit as a few numbers, for the smoothing at the end."""
        buf = self._buffer
        if buf is None:
            buf = self._buffer = ColumnBuffer(
                uid=np.int32, frame=np.int32, timestamp_ns=np.int64, detection=np.int32, on_track=np.int8,
                distance=(np.float64, len(self._estimators)),
            )  # fmt: skip
        at = buf.extend(len(rows))
        cols = buf.data
        cols["uid"][at] = uid
        cols["frame"][at] = result.frame.index
        cols["timestamp_ns"][at] = result.frame.timestamp_ns
        cols["detection"][at] = rows
        cols["on_track"][at] = -1 if result.on_track is None else result.on_track[rows]
        distance = cols["distance"]
        estimates = result.estimates
        for j, name in enumerate(self._estimators):
            distance[at, j] = estimates[name].metres[rows]
