"""The renderer: frames, ground truth, rails and rail marks of a scenario.

What is static is computed once: the scene as an ideal (undistorted) pinhole image of the
undisturbed camera, with a margin for vibration and distortion; the distortion remap tables; the
fixed-pattern noise; a pool of temporal noise. A frame then costs one homography warp (when the
camera vibrates: a pitch change is a pure rotation, hence a homography), one remap (when the lens
distorts), the people (ray-cast on small patches), blur and noise. A camera on a moving train
sees another scene in every frame: its background is shaded anew for each frame (see
``ShiftingShader``), then warped for the vibration as a still camera's is. Everything random comes from the scenario's seed and the frame index, so frames are
byte-identical and can be rendered in any order.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import cv2
import numpy as np

from fuzzyh_batch.calibration.marks import RailMark, RailMarks
from fuzzyh_batch.synth.background import ShiftingShader, render_background, surface_view
from fuzzyh_batch.synth.camera import Camera, rotation_world_to_camera
from fuzzyh_batch.synth.people import PlacedPerson, coverages, supersampling
from fuzzyh_batch.synth.scenario import PersonModel, Scenario
from fuzzyh_batch.synth.track import Track
from fuzzyh_batch.synth.train import TrainPath
from fuzzyh_batch.types import Frame, Rails

KELVIN = 273.15
CENTIKELVIN = 100.0  # 16-bit counts: 0.01 K per count, as radiometric cores' "TLinear" output
CALIBRATION_DISTANCES = (400.0, 500.0, 600.0, 700.0, 800.0, 900.0, 950.0)
SWAY_COMPONENTS = 8  # sinusoids summed into the random sway


@dataclass(frozen=True)
class TruthObject:
    """Ground truth of one object in one frame. Image coordinates as the camera module says
    (pixel centres at integers); ``box`` is clipped to the image, ``truncated`` when clipping
    cut it; ``occluded`` when the track surface hides the feet (behind a crest): the box then
    ends at the surface, the foot point is where the hidden feet are, and ``height_px`` is the
    whole body's."""

    object_id: int
    label: str
    distance_m: float
    lateral_m: float
    box: tuple[float, float, float, float]
    foot: tuple[float, float]
    height_px: float
    truncated: bool = False
    occluded: bool = False


class Renderer:
    """Renders a scenario: ``frame(i)``, ``truth(i)``, ``rails(i)``, ``marks()``, ``project``,
    ``backproject``. Deterministic for a scenario and its seed; frames in any order."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        cam = scenario.camera
        self.track = Track(scenario.track)
        fx, fy = cam.focal
        cx, cy = cam.principal_point
        rotation = rotation_world_to_camera(cam.pitch_deg, cam.yaw_deg, cam.roll_deg)
        # the camera as calibrated: on its stand, or mounted on the train over a level straight track
        self.mounted = Camera(fx, fy, cx, cy, cam.k1, cam.k2, np.array([cam.lateral_m, 0.0, cam.height_m]), rotation)
        self.path = TrainPath(scenario, self.track) if scenario.train is not None else None
        # a train at speed sees another scene in every frame; a standing one, one scene
        self.moving = self.path is not None and scenario.train.speed_kmh > 0
        self.camera = self._camera_at_chainage(self.chainage(0))
        self.width, self.height = cam.width, cam.height
        self.fps = float(cam.fps)
        self.frame_count = scenario.frame_count
        self.recording = scenario.name
        self._pitch = self._pitch_offsets()
        self._roll = self._roll_offsets()
        self._rail_points: list[np.ndarray] | None = None
        self._patches: dict = {}  # (person, place, pitch offset) -> drawn patch: static people cost once
        self._placed: dict = {}  # (person, place) -> PlacedPerson
        self._canvas = None  # the empty scene, rendered for the first frame: marks, truth and rails need none
        self._background_ready = False
        self._setup_noise()

    # ------------------------------------------------------------------ public contract

    @property
    def image_size(self) -> tuple[int, int]:
        return self.width, self.height

    def timestamp_ns(self, index: int) -> int:
        return int(round(index * 1e9 / self.fps))

    def chainage(self, index: int | None) -> float:
        """Where along the track the camera of frame ``index`` is (None: at the start), metres:
        0 for a still camera."""
        if self.path is None:
            return 0.0
        return self.path.chainage(0.0 if index is None else index / float(self.scenario.camera.fps))

    def _camera_at_chainage(self, chainage: float) -> Camera:
        if self.path is None:
            return self.mounted
        position, rotation = self.path.pose(chainage)
        m = self.mounted
        return Camera(m.fx, m.fy, m.cx, m.cy, m.k1, m.k2, position, rotation)

    def camera_at(self, index: int) -> Camera:
        """The camera of frame ``index``: where the train has taken it, with that frame's pitch
        and roll jitter."""
        base = self._camera_at_chainage(self.chainage(index)) if self.moving else self.camera
        delta = float(self._pitch[index]) if len(self._pitch) else 0.0
        roll = float(self._roll[index]) if len(self._roll) else 0.0
        if delta == 0.0 and roll == 0.0:
            return base
        c, s = math.cos(delta), math.sin(delta)
        tilt = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])  # + = looking further down
        rotation = tilt @ base.rotation
        if roll != 0.0:
            c, s = math.cos(roll), math.sin(roll)
            rotation = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ rotation  # + = clockwise from behind
        return base.with_rotation(rotation)

    def pitch_offset_px(self, index: int) -> float:
        """How far frame ``index`` shows the scene below where its calibration puts it, pixels:
        the row of the vanishing point of the rails under the camera, in this frame less in the
        calibration (the camera on its stand, or mounted over a level straight track). + = the
        scene appears lower (the camera pitched up), as ``Rails.pitch_offset_px``."""
        ahead = self.track.tangent(self.chainage(index))
        calibrated = np.array([0.0, 1.0, 0.0]) if self.path is not None else ahead  # level straight, or the scene itself
        cam = self.camera_at(index)
        v = cam.project(cam.position + 1e7 * ahead)[0, 1]
        v_calibrated = self.mounted.project(self.mounted.position + 1e7 * calibrated)[0, 1]
        return float(v - v_calibrated)

    def frame(self, index: int, *, people: bool = True) -> Frame:
        """Frame ``index``; ``people=False`` renders the empty scene (same noise)."""
        self._check(index)
        temps = self._temperatures(index, people)
        sc = self.scenario
        lo, hi = sc.scene.display_range_c
        if sc.camera.bit_depth == 16:
            raw = np.clip(np.rint((temps + KELVIN) * CENTIKELVIN), 0, 65535).astype(np.uint16)
            image = self._display(temps, lo, hi)
            return Frame(self.recording, index, self.timestamp_ns(index), image, raw)
        return Frame(self.recording, index, self.timestamp_ns(index), self._display(temps, lo, hi), None)

    def truth(self, index: int) -> list["TruthObject"]:
        """Every person visible in frame ``index``, nearest last."""
        self._check(index)
        cam = self.camera_at(index)
        out = []
        for pid, person, placed, (lat, dist) in self._people_at(index):
            box = placed.image_box(cam)
            if box is None:
                continue
            x1, y1, x2, y2 = box
            body_px = y2 - y1
            occluded = False
            if self.track.has_crest:
                seen_from = placed.visible_from(cam, self.track)
                if seen_from >= person.height_m:
                    continue
                if seen_from > 0:  # behind a crest: the box ends where the surface cuts the body
                    occluded = True
                    y2 = min(y2, float(cam.project(placed.foot + np.array([0.0, 0.0, seen_from]))[0, 1]))
            cx1, cy1 = max(x1, -0.5), max(y1, -0.5)
            cx2, cy2 = min(x2, self.width - 0.5), min(y2, self.height - 0.5)
            if cx2 <= cx1 or cy2 <= cy1:
                continue
            foot = cam.project(placed.foot[None])[0]
            out.append(
                TruthObject(
                    object_id=pid,
                    label=person.label,
                    distance_m=dist,
                    lateral_m=lat,
                    box=(cx1, cy1, cx2, cy2),
                    foot=(float(foot[0]), float(foot[1])),
                    height_px=body_px,
                    truncated=(cx1, cy1, cx2, cy2) != (x1, y1, x2, y2),
                    occluded=occluded,
                )
            )
        return out

    def rails(self, index: int | None = None, step_px: float = 0.5) -> Rails | None:
        """The rail centre lines as the camera of frame ``index`` sees them (undisturbed camera
        when None), clipped to the image and to the visible track, with a vertex about every
        ``step_px`` pixels along each rail; None when not visible."""
        cam = self.camera if index is None else self.camera_at(index)
        half = self.track.gauge_m / 2.0
        if self.moving:  # sampled from where the camera is
            s = self.chainage(index) + self._rail_samples(self.scenario.track.visible_length_m - self.chainage(index))
            rail_points = [self.track.to_world(np.full_like(s, x), s) for x in (-half, half)]
        else:
            if self._rail_points is None:  # the rails do not move: their world points are made once
                s = self._rail_samples(self.scenario.track.visible_length_m)
                self._rail_points = [self.track.to_world(np.full_like(s, x), s) for x in (-half, half)]
            rail_points = self._rail_points
        lines = []
        for points in rail_points:
            uv = cam.project(points)
            keep = self._visible_run(uv)
            if keep.sum() < 2:
                return None
            lines.append(_decimate(uv[keep], step_px))
        return Rails(lines[0], lines[1], gauge_m=self.track.gauge_m)

    @staticmethod
    def _rail_samples(end: float) -> np.ndarray:
        """Distances from the camera along the track to sample the rails at, up to ``end``."""
        near = 1.0 / np.linspace(1.0 / 1.0, 1.0 / min(50.0, end), 400)
        far = np.arange(50.0, end, 0.25) if end > 50.0 else np.zeros(0)
        return np.unique(np.concatenate([near, far, [end]]))

    def marks(self, distances=None) -> RailMarks:
        """Rail marks of the undisturbed camera: image points of both rails at known distances.
        Default: every 50 m from 50 m to the track's visible end plus 400, 500, ..., 950 m;
        only marks whose both points are inside the image and in view.

        On a train, the marks are those of its calibration: the camera as mounted, on the body
        standing on a level straight track (the scene's own track moves under it)."""
        camera, track = self._calibration_view()
        end = self.scenario.track.visible_length_m
        if distances is None:
            distances = sorted(set(np.arange(50.0, end + 1e-9, 50.0).tolist()) | {d for d in CALIBRATION_DISTANCES if d <= end})
        distances = np.asarray(sorted(float(d) for d in distances if 0 < d <= end))
        if len(distances) == 0:
            return RailMarks(image_size=self.image_size, gauge_m=self.track.gauge_m, marks=[])
        half = track.gauge_m / 2.0
        left = camera.project(track.to_world(np.full_like(distances, -half), distances))
        right = camera.project(track.to_world(np.full_like(distances, half), distances))
        visible = self._visible_run(left, require_contiguous=False) & self._visible_run(right, require_contiguous=False)
        visible &= self._unoccluded(distances, camera, track)
        marks = [
            RailMark(distance_m=float(d), left=(float(lp[0]), float(lp[1])), right=(float(rp[0]), float(rp[1])))
            for d, lp, rp, ok in zip(distances, left, right, visible)
            if ok
        ]
        return RailMarks(image_size=self.image_size, gauge_m=self.track.gauge_m, marks=marks)

    def project(self, xyz, index: int | None = None) -> np.ndarray:
        """Track coordinates (N, 3): x across the track, y distance along it from the camera,
        z up from the track surface -> (N, 2) image points of the undisturbed camera at the
        start (or of frame ``index``); NaN behind the camera."""
        xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
        cam = self.camera if index is None else self.camera_at(index)
        return cam.project(self.track.to_world(xyz[:, 0], xyz[:, 1] + self.chainage(index), xyz[:, 2]))

    def backproject(self, uv, index: int | None = None) -> np.ndarray:
        """Image points (N, 2) -> (N, 2) track-surface coordinates (lateral, distance from the
        camera) where the rays meet the surface; NaN where they do not (above the horizon)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        cam = self.camera if index is None else self.camera_at(index)
        t, l, s = self.track.intersect(cam.position, cam.pixel_rays(uv[:, 0], uv[:, 1]))
        s = s - self.chainage(index)
        return np.stack([np.where(np.isfinite(t), l, np.nan), np.where(np.isfinite(t), s, np.nan)], axis=1)

    def with_people(self, people) -> "Renderer":
        """The same scene with other people (a list of person models or mappings): shares the
        rendered background and noise, so it costs nothing to set up."""
        scenario = self.scenario.with_overrides(people=[p if isinstance(p, dict) else p.model_dump() for p in people])
        if not self._background_ready:
            self._setup_background()  # before the copy, so that every copy shares it
        other = copy.copy(self)
        other.scenario = scenario
        other._patches = {}
        other._placed = {}
        return other

    def __iter__(self):
        for i in range(self.frame_count):
            yield self.frame(i)

    def __len__(self) -> int:
        return self.frame_count

    # ------------------------------------------------------------------ geometry helpers

    def _check(self, index: int) -> None:
        if not 0 <= index < self.frame_count:
            raise IndexError(f"frame {index} out of range 0..{self.frame_count - 1}")

    def _inside(self, uv: np.ndarray) -> np.ndarray:
        return (
            np.isfinite(uv).all(axis=1)
            & (uv[:, 0] >= -0.5)
            & (uv[:, 0] <= self.width - 0.5)
            & (uv[:, 1] >= -0.5)
            & (uv[:, 1] <= self.height - 0.5)
        )

    def _visible_run(self, uv: np.ndarray, require_contiguous: bool = True) -> np.ndarray:
        """Points (ordered by distance) inside the image and not hidden behind a crest: on a
        visible stretch the image row keeps decreasing with distance."""
        inside = self._inside(uv)
        v = np.where(np.isfinite(uv[:, 1]), uv[:, 1], np.inf)
        running_min = np.minimum.accumulate(np.concatenate([[np.inf], v[:-1]]))
        keep = inside & (v < running_min)
        if require_contiguous and keep.any():
            # the longest contiguous stretch, so a polyline never jumps across a gap
            idx = np.flatnonzero(keep)
            breaks = np.flatnonzero(np.diff(idx) > 1)
            starts = np.concatenate([[0], breaks + 1])
            ends = np.concatenate([breaks, [len(idx) - 1]])
            best = np.argmax(ends - starts)
            keep = np.zeros_like(keep)
            keep[idx[starts[best]] : idx[ends[best]] + 1] = True
        return keep

    def _calibration_view(self) -> tuple[Camera, Track]:
        """The camera and track of the calibration: the scene itself for a still camera; for a
        train, the mounted camera over a level straight track."""
        if self.path is None:
            return self.camera, self.track
        tm = self.scenario.track
        level = tm.model_copy(update={"profile": [tm.profile[0].model_copy(update={"grade_pct": 0.0})], "curve": None})
        return self.mounted, Track(level)

    @staticmethod
    def _unoccluded(distances: np.ndarray, camera: Camera, track: Track) -> np.ndarray:
        """Whether the track centre at each distance is seen (no crest of the profile in front)."""
        s = 1.0 / np.linspace(1.0 / 2.0, 1.0 / max(float(distances.max()), 3.0), 2000)
        uv = camera.project(track.to_world(np.zeros_like(s), s))
        v = np.where(np.isfinite(uv[:, 1]), uv[:, 1], np.inf)
        v_at = np.interp(distances, s, v)
        min_before = np.array([v[s < d].min() if (s < d).any() else np.inf for d in distances])
        return v_at <= min_before + 1e-9

    # ------------------------------------------------------------------ people

    def _people_at(self, index: int):
        """(id, model, placed person, (lateral, distance from the camera)) of each person
        present in frame ``index``, farthest first (the painter's order)."""
        t = index / self.fps
        here = self.chainage(index)
        camera_position = self.camera_at(index).position if self.moving else self.camera.position
        out = []
        for pid, person in zip(self.scenario.person_ids, self.scenario.people):
            where = _trajectory_at(person, t)
            if where is None:
                continue
            placed = None if self.moving else self._placed.get((pid, where))
            if placed is None:
                foot = self.track.to_world(*where)
                placed = PlacedPerson.facing(foot, camera_position, person.height_m, person.width_m)
                if not self.moving:
                    if len(self._placed) > 4096:  # walkers: a new place every frame
                        self._placed.clear()
                    self._placed[(pid, where)] = placed
            out.append((pid, person, placed, (where[0], where[1] - here)))
        out.sort(key=lambda item: -item[3][1])
        return out

    def _draw_people(self, temps: np.ndarray, index: int) -> None:
        delta = float(self._pitch[index]) if len(self._pitch) else 0.0
        cam = self.camera_at(index)
        present = self._people_at(index)
        # a moving camera never sees a person the same way twice: its keys name the frame
        keys = [(pid, where, delta, index if self.moving else None, float(self._roll[index]) if len(self._roll) else 0.0) for pid, _, _, where in present]
        missing = [(key, person, placed) for key, (_, person, placed, _) in zip(keys, present) if key not in self._patches]
        drawn_now = self._person_patches(cam, missing) if missing else {}
        patches = [drawn_now[key] if key in drawn_now else self._patches[key] for key in keys]
        if len(self._patches) + len(drawn_now) > 256:  # walking people and a shaking camera rarely repeat
            self._patches.clear()
        self._patches.update(drawn_now)
        for drawn in patches:
            if drawn is None:
                continue
            r0, c0, alpha, apparent = drawn
            patch = temps[r0 : r0 + alpha.shape[0], c0 : c0 + alpha.shape[1]]
            patch += alpha * (apparent - patch)

    def _person_patches(self, cam: Camera, people) -> dict:
        """key -> (row, column, coverage, apparent temperature) of each person's patch, or None
        when it is not in the image; people of the same ray density are ray-cast in one batch."""
        out, groups = {}, {}
        for key, person, placed in people:
            out[key] = None
            box = placed.image_box(cam)
            if box is None:
                continue
            x1, y1, x2, y2 = box
            c0, c1 = max(int(math.floor(x1 + 0.5)), 0), min(int(math.floor(x2 + 0.5)), self.width - 1)
            r0, r1 = max(int(math.floor(y1 + 0.5)), 0), min(int(math.floor(y2 + 0.5)), self.height - 1)
            if c1 < c0 or r1 < r0:
                continue
            cols = np.arange(c0, c1 + 1, dtype=np.float64)
            rows = np.arange(r0, r1 + 1, dtype=np.float64)
            groups.setdefault(supersampling(y2 - y1), []).append((key, person, placed, cols, rows))
        occluder = self.track if self.track.has_crest else None
        sc = self.scenario.scene
        for ss, jobs in groups.items():
            shares = coverages(cam, [(placed, cols, rows) for _, _, placed, cols, rows in jobs], ss, occluder)
            for (key, person, placed, cols, rows), alpha in zip(jobs, shares):
                tau = math.exp(-float(np.linalg.norm(placed.foot - cam.position)) / sc.attenuation_length_m)
                apparent = person.temperature_c * tau + sc.temperatures_c.atmosphere * (1.0 - tau)
                out[key] = (int(rows[0]), int(cols[0]), alpha.astype(np.float32), np.float32(apparent))
        return out

    # ------------------------------------------------------------------ pixels

    def _pitch_offsets(self) -> np.ndarray:
        """Pitch of each frame's camera against its mount, radians (+ = looking further down):
        the sinusoid, the per-frame jitter and the sway. A frame's value depends on its time
        alone, not on the recording's length."""
        vib = self.scenario.camera.vibration
        if not vib.active:
            return np.zeros(0)
        rng = np.random.default_rng([self.scenario.seed, 2])
        t = np.arange(self.frame_count) / self.fps
        phase = rng.uniform(0, 2 * np.pi)
        jitter = np.clip(rng.standard_normal(self.frame_count), -4, 4) * vib.random_deg
        pitch = vib.amplitude_deg * np.sin(2 * np.pi * vib.frequency_hz * t + phase) + jitter
        if vib.sway_deg > 0:
            # a sum of sinusoids of random frequencies (a fifth of sway_hz to sway_hz) and
            # phases: band-limited noise whose standard deviation is sway_deg
            rng = np.random.default_rng([self.scenario.seed, 5])
            freq = rng.uniform(0.2, 1.0, SWAY_COMPONENTS) * vib.sway_hz
            phases = rng.uniform(0, 2 * np.pi, SWAY_COMPONENTS)
            amplitude = vib.sway_deg * math.sqrt(2.0 / SWAY_COMPONENTS)
            pitch = pitch + amplitude * np.sin(2 * np.pi * freq[None, :] * t[:, None] + phases[None, :]).sum(axis=1)
        return np.radians(pitch)

    def _roll_offsets(self) -> np.ndarray:
        """Roll of each frame's camera against its mount, radians (+ = clockwise from behind)."""
        vib = self.scenario.camera.vibration
        if vib.roll_deg <= 0:
            return np.zeros(0)
        rng = np.random.default_rng([self.scenario.seed, 6])
        return np.radians(np.clip(rng.standard_normal(self.frame_count), -4, 4) * vib.roll_deg)

    def _setup_background(self) -> None:
        cam, w, h = self.camera, self.width, self.height
        vib = self.scenario.camera.vibration
        max_pitch = math.radians(vib.amplitude_deg + 4 * vib.random_deg + 2 * vib.sway_deg + 4 * vib.roll_deg)
        margin = int(math.ceil(max_pitch * max(cam.fx, cam.fy))) + 3 if vib.active else 0
        if cam.distorted:
            # ideal-image positions of the output pixels: the canvas must hold all of them
            uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
            x, y = cam.undistort_normalized((uu - cam.cx) / cam.fx, (vv - cam.cy) / cam.fy)
            iu, iv = x * cam.fx + cam.cx, y * cam.fy + cam.cy
            margin += 2
            ox, oy = math.floor(iu.min()) - margin, math.floor(iv.min()) - margin
            cw, ch = math.ceil(iu.max()) - ox + margin + 1, math.ceil(iv.max()) - oy + margin + 1
            self._remap = ((iu - ox).astype(np.float32), (iv - oy).astype(np.float32))  # float maps remap faster than fixed-point here
        else:
            ox, oy, cw, ch = -margin, -margin, w + 2 * margin, h + 2 * margin
            self._remap = None
        self._origin = (ox, oy)
        self._canvas_size = (cw, ch)
        self._canvas = None if self.moving else render_background(self.scenario, cam, self.track, (ox, oy), (cw, ch))
        self._background_ready = True
        self._uniform_from = self._uniform_chainage()
        self._shaders: dict = {}  # the uniform view's shader, shared by the copies with_people makes

    def _uniform_chainage(self) -> float:
        """Chainage from which on a moving camera sees the same view everywhere (the scene only
        shifted along the track): the train is past the last gradient change and the curve's
        start. -inf for a straight track of one gradient; inf for a still camera."""
        if not self.moving:
            return math.inf
        tm = self.scenario.track
        changes = [seg.from_m for seg in tm.profile[1:]] + ([tm.curve.start_m] if tm.curve is not None else [])
        return max(changes) + self.scenario.train.bogie_spacing_m + 1.0 if changes else -math.inf

    def _moving_shader(self, index: int, base: Camera) -> tuple[ShiftingShader, float]:
        """The shader of a moving camera's frame without its vibration, and the shift to shade
        it with: once the track looks the same from everywhere, one view shifted along the
        track; before, the view of this very pose (the last few kept: a frame is often drawn
        with and without people)."""
        here = self.chainage(index)
        size, origin = self._canvas_size, self._origin
        if here < self._uniform_from:
            recent = self._shaders.setdefault("recent", {})
            if index not in recent:
                if len(recent) >= 2:
                    recent.pop(next(iter(recent)))
                view = surface_view(self.scenario, base, self.track, origin, size)
                recent[index] = ShiftingShader(self.scenario, view, tabulate=False)
            return recent[index], 0.0
        reference = max(self._uniform_from, self.chainage(0))  # fixed: frames come in any order
        shader = self._shaders.get("uniform")
        if shader is None:
            view = surface_view(self.scenario, self._camera_at_chainage(reference), self.track, origin, size)
            shader = self._shaders["uniform"] = ShiftingShader(self.scenario, view)
        return shader, here - reference

    def _background(self, index: int) -> np.ndarray:
        """The empty scene as the camera of frame ``index`` sees it (float32, a fresh array): the
        canvas of the camera without its vibration, warped by the vibration's rotation (a pure
        rotation: a homography), remapped when the lens distorts. A moving camera's canvas is
        shaded for the frame without the rails, which are drawn after the warp, exactly where
        each pixel of the warped picture looks."""
        if not self._background_ready:
            self._setup_background()
        (ox, oy), w, h = self._origin, self.width, self.height
        if self.moving:
            base = self._camera_at_chainage(self.chainage(index))
            shader, shift = self._moving_shader(index, base)
            canvas = shader(shift, rails=False)
        else:
            base, shader, shift, canvas = self.camera, None, 0.0, self._canvas
        origin = np.array([[1.0, 0.0, -ox], [0.0, 1.0, -oy], [0.0, 0.0, 1.0]])  # image point -> canvas pixel
        delta = float(self._pitch[index]) if len(self._pitch) else 0.0
        roll = float(self._roll[index]) if len(self._roll) else 0.0
        if delta != 0.0 or roll != 0.0:
            K = base.K
            rotation = base.rotation @ self.camera_at(index).rotation.T  # frame camera -> base camera
            flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
            if self._remap is None:
                # output pixel -> ray in frame camera -> base camera -> canvas pixel
                to_canvas = origin @ K @ rotation @ np.linalg.inv(K)
                picture = cv2.warpPerspective(canvas, to_canvas, (w, h), flags=flags, borderMode=cv2.BORDER_REPLICATE)
            else:  # a canvas still: the remap reads it
                to_canvas = origin @ K @ rotation @ np.linalg.inv(K) @ np.linalg.inv(origin)
                size = (canvas.shape[1], canvas.shape[0])
                picture = cv2.warpPerspective(canvas, to_canvas, size, flags=flags, borderMode=cv2.BORDER_REPLICATE)
        elif self._remap is None:
            to_canvas, picture = origin, canvas[-oy : -oy + h, -ox : -ox + w].copy()
        else:
            to_canvas, picture = np.eye(3), canvas
        if shader is not None:  # the canvas was shaded for this frame: it may be drawn on
            picture = shader.add_rails(picture, to_canvas, shift)
        if self._remap is not None:
            return cv2.remap(picture, self._remap[0], self._remap[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return picture

    def _setup_noise(self) -> None:
        cam = self.scenario.camera
        rng = np.random.default_rng([self.scenario.seed, 3])
        h, w = self.height, self.width
        fpn = rng.standard_normal((h, w)) * 0.8 + rng.standard_normal((1, w)) * 0.6  # pixels + column stripes
        self._fpn = (fpn * cam.fixed_pattern_k).astype(np.float32)
        self._pool = None
        if cam.noise_k > 0:
            pad = 64
            self._pool = (rng.standard_normal((2, h + pad, w + pad), dtype=np.float32) * np.float32(cam.noise_k / math.sqrt(2.0)))

    def _temperatures(self, index: int, people: bool) -> np.ndarray:
        temps = self._background(index)
        if people:
            self._draw_people(temps, index)
        cam = self.scenario.camera
        if cam.blur_px > 0:
            temps = cv2.GaussianBlur(temps, (0, 0), cam.blur_px)
        temps += self._fpn
        if self._pool is not None:
            # two windows of a noise pool at per-frame random offsets: white noise, cheaply
            rng = np.random.default_rng([self.scenario.seed, 4, index])
            pad = self._pool.shape[1] - self.height
            oy, ox = rng.integers(0, pad + 1, size=(2, 2))
            temps += self._pool[0, oy[0] : oy[0] + self.height, ox[0] : ox[0] + self.width]
            temps += self._pool[1, oy[1] : oy[1] + self.height, ox[1] : ox[1] + self.width]
        return temps

    @staticmethod
    def _display(temps: np.ndarray, lo: float, hi: float) -> np.ndarray:
        scale = 255.0 / (hi - lo)
        out = (temps - np.float32(lo)) * np.float32(scale) + np.float32(0.5)
        np.clip(out, 0, 255, out=out)
        return out.astype(np.uint8)


def _trajectory_at(person: PersonModel, t: float):
    """(lateral, distance) of a person at time t, or None when not present."""
    way = person.trajectory
    if len(way) == 1:
        return way[0].lateral_m, way[0].distance_m
    times = [w.t for w in way]
    if t < times[0] - 1e-9 or t > times[-1] + 1e-9:
        return None
    dist = float(np.interp(t, times, [w.distance_m for w in way]))
    lat = float(np.interp(t, times, [w.lateral_m for w in way]))
    return lat, dist


def _decimate(uv: np.ndarray, step_px: float) -> np.ndarray:
    """Keep a vertex whenever the polyline has run ``step_px`` pixels since the last kept one
    (and both ends)."""
    seg = np.linalg.norm(np.diff(uv, axis=0), axis=1)
    run = np.concatenate([[0.0], np.cumsum(seg)])
    bucket = np.floor(run / step_px)
    keep = np.concatenate([[True], bucket[1:] != bucket[:-1]])
    keep[-1] = True
    return uv[keep]
