"""The scenario file: camera, track, scene temperatures and objects of a synthetic recording.

A scenario is a YAML file validated by :class:`Scenario`. Shipped scenarios live in
``fuzzyh_batch/synth/scenarios/<name>.yaml`` and load by name. Every length is in metres,
every angle in degrees, every temperature in degrees Celsius.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from fuzzyh_batch.calibration.camera import PinholeIntrinsics
from fuzzyh_batch.calibration.marks import read_yaml_model
from fuzzyh_batch.errors import CalibrationError, FuzzyhError


class ScenarioError(FuzzyhError):
    """A scenario file is missing or invalid (exit code 2)."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Vibration(_Model):
    """How the camera shakes on its mount: pitch as a sinusoid, a low-frequency random sway and
    white per-frame jitter; roll as white per-frame jitter."""

    amplitude_deg: float = Field(0.0, ge=0, description="amplitude of the sinusoidal pitch oscillation, degrees")
    frequency_hz: float = Field(2.0, ge=0, description="frequency of the pitch oscillation, hertz")
    random_deg: float = Field(0.0, ge=0, description="standard deviation of random per-frame pitch jitter, degrees")
    sway_deg: float = Field(
        0.0, ge=0, description="standard deviation of a low-frequency random pitch sway (the body rocking on its springs), degrees"
    )
    sway_hz: float = Field(0.8, gt=0, description="highest frequency of the sway (its components lie between a fifth of it and it), hertz")
    roll_deg: float = Field(0.0, ge=0, description="standard deviation of random per-frame roll jitter, degrees")

    @property
    def active(self) -> bool:
        return self.amplitude_deg > 0 or self.random_deg > 0 or self.sway_deg > 0 or self.roll_deg > 0


class CameraModel(PinholeIntrinsics):
    """The scenario's camera: intrinsics as a calibration's camera model has them (the same
    axes and angles), a lens with k1 and k2, and the sensor's noise."""

    image_size: tuple[int, int] = Field((640, 480), description="image width and height, pixels")
    fx: float = Field(5000.0, gt=0, description="focal length along image columns, pixels")
    height_m: float = Field(3.5, gt=0, description="height of the optical centre above the rail plane, metres")
    lateral_m: float = Field(0.0, description="offset of the camera from the track centre line, metres, + = right")
    pitch_deg: float = Field(0.0, description="downward tilt of the optical axis, degrees (+ = looking down)")
    yaw_deg: float = Field(0.0, description="turn of the optical axis from the track direction, degrees (+ = right)")
    roll_deg: float = Field(0.0, description="rotation about the optical axis, degrees (+ = clockwise as seen from behind)")
    k1: float = Field(0.0, description="radial distortion coefficient k1 (OpenCV model)")
    k2: float = Field(0.0, description="radial distortion coefficient k2 (OpenCV model)")
    fps: float = Field(60.0, gt=0, description="frame rate, frames per second")
    bit_depth: Literal[8, 16] = Field(8, description="8: mono8 display counts; 16: mono16 radiometric counts (0.01 K)")
    noise_k: float = Field(0.05, ge=0, description="temporal noise standard deviation, kelvin")
    fixed_pattern_k: float = Field(0.05, ge=0, description="fixed-pattern non-uniformity standard deviation, kelvin")
    blur_px: float = Field(0.0, ge=0, description="optical blur, Gaussian sigma in pixels")
    vibration: Vibration = Field(default_factory=Vibration, description="pitch jitter of the camera mount")

    @property
    def width(self) -> int:
        return int(self.image_size[0])

    @property
    def height(self) -> int:
        return int(self.image_size[1])


class GradeSegment(_Model):
    from_m: float = Field(description="distance along the track where this gradient starts, metres")
    grade_pct: float = Field(description="gradient, per cent (rise over horizontal run; + = uphill away from the camera)")


class Curve(_Model):
    start_m: float = Field(0.0, ge=0, description="distance along the track where the curve starts, metres")
    radius_m: float = Field(description="curve radius, metres; + = curving right, - = curving left")

    @field_validator("radius_m")
    @classmethod
    def _radius(cls, v):
        if abs(v) < 50:
            raise ValueError("a curve radius must be at least 50 m in magnitude")
        return v


class Sleepers(_Model):
    spacing_m: float = Field(0.6, gt=0, description="distance between sleeper centres, metres")
    width_m: float = Field(0.26, gt=0, description="sleeper width along the track, metres")
    length_m: float = Field(2.6, gt=0, description="sleeper length across the track, metres")


class TrackModel(_Model):
    gauge_m: float = Field(1.435, gt=0, description="distance between the rail centre lines, metres")
    rail_width_m: float = Field(0.072, gt=0, description="width of a rail head, metres")
    ballast_width_m: float = Field(3.6, gt=0, description="width of the ballast bed, metres")
    visible_length_m: float = Field(1100.0, gt=0, description="how far the track goes, metres")
    profile: list[GradeSegment] = Field(
        default_factory=lambda: [GradeSegment(from_m=0.0, grade_pct=0.0)],
        description="vertical profile: piecewise constant gradients",
    )
    curve: Curve | None = Field(None, description="one horizontal curve, or none for a straight track")
    sleepers: Sleepers = Field(default_factory=Sleepers, description="sleeper pattern")

    @field_validator("profile")
    @classmethod
    def _profile(cls, v):
        if not v:
            raise ValueError("profile needs at least one gradient segment")
        starts = [seg.from_m for seg in v]
        if starts[0] != 0:
            raise ValueError("the first gradient segment must start at from_m: 0")
        if any(b <= a for a, b in zip(starts, starts[1:])):
            raise ValueError("gradient segments must have increasing from_m")
        if any(abs(seg.grade_pct) > 10 for seg in v):
            raise ValueError("gradients beyond 10 % are not railway tracks")
        return v


class Temperatures(_Model):
    sky_zenith: float = Field(-20.0, description="sky temperature straight up, degrees Celsius")
    sky_horizon: float = Field(0.0, description="sky temperature at the horizon, degrees Celsius")
    ground: float = Field(6.0, description="terrain beside the track, degrees Celsius")
    ballast: float = Field(8.0, description="ballast bed, degrees Celsius")
    sleepers: float = Field(7.0, description="sleepers, degrees Celsius")
    rails: float = Field(3.0, description="rail heads, degrees Celsius")
    atmosphere: float = Field(2.0, description="air along the line of sight (what distant things fade to), degrees Celsius")


class SceneModel(_Model):
    temperatures_c: Temperatures = Field(default_factory=Temperatures, description="temperatures of the scene")
    ground_texture_k: float = Field(1.0, ge=0, description="amplitude of the terrain's temperature texture, kelvin")
    attenuation_length_m: float = Field(6000.0, gt=0, description="atmospheric transmission 1/e length, metres")
    display_range_c: tuple[float, float] = Field(
        (-15.0, 35.0), description="temperatures mapped to 0 and 255 in the 8-bit image, degrees Celsius"
    )

    @field_validator("display_range_c")
    @classmethod
    def _range(cls, v):
        if v[1] <= v[0]:
            raise ValueError("display_range_c must be [low, high] with high > low")
        return v


class Waypoint(_Model):
    t: float = Field(ge=0, description="time from the start of the recording, seconds")
    distance_m: float = Field(
        gt=0, description="where along the track the person is (chainage from the track's start, where a still "
        "camera stands): the distance from a still camera, metres"
    )
    lateral_m: float = Field(0.0, description="offset from the track centre line, metres, + = right")


class PersonModel(_Model):
    id: int | None = Field(None, ge=0, description="object id in truth.csv (default: position in the list, from 1)")
    label: str = Field("person", description="class name")
    height_m: float = Field(1.75, gt=0, description="body height, metres")
    width_m: float = Field(0.5, gt=0, description="body width (shoulders and arms), metres")
    temperature_c: float = Field(28.0, description="apparent surface temperature, degrees Celsius")
    trajectory: list[Waypoint] = Field(
        description="waypoints, linearly interpolated; present from the first to the last waypoint time "
        "(always, when there is only one)"
    )

    @field_validator("trajectory")
    @classmethod
    def _trajectory(cls, v):
        if not v:
            raise ValueError("a trajectory needs at least one waypoint")
        times = [w.t for w in v]
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ValueError("waypoint times must increase")
        return v


class Train(_Model):
    """The camera on a moving train: it runs along the track's centre line at a constant speed,
    its body pitching and turning with the track (the chord between its bogies), the camera
    mounted on it as ``camera`` says (height, lateral offset and angles against the track under
    it)."""

    speed_kmh: float = Field(0.0, ge=0, le=400, description="speed along the track, kilometres per hour")
    start_m: float = Field(0.0, ge=0, description="where along the track (chainage) the camera is at the start, metres")
    bogie_spacing_m: float = Field(
        15.0, ge=0, description="distance between the bogies: the body lies along the chord from the rear one to the front one, "
        "under the camera; 0: along the track's tangent at the camera, metres"
    )

    @property
    def speed_m_s(self) -> float:
        return self.speed_kmh / 3.6


class Scenario(_Model):
    name: str = Field("", description="scenario name, also the recording id (default: the file name)")
    description: str = Field("", description="what the scenario shows")
    duration_s: float = Field(10.0, gt=0, description="length of the recording, seconds")
    seed: int = Field(0, ge=0, description="random seed of noise, texture and jitter")
    camera: CameraModel = Field(default_factory=CameraModel)
    track: TrackModel = Field(default_factory=TrackModel)
    scene: SceneModel = Field(default_factory=SceneModel)
    people: list[PersonModel] = Field(default_factory=list, description="people in the scene")
    train: Train | None = Field(
        None, description="the camera rides a train along the track (default: it stands still at the start of the track)"
    )

    @model_validator(mode="after")
    def _ids(self):
        ids = [p.id if p.id is not None else i + 1 for i, p in enumerate(self.people)]
        if len(set(ids)) != len(ids):
            raise ValueError("people ids must be unique")
        return self

    @model_validator(mode="after")
    def _train_on_track(self):
        if self.train is not None:
            end = self.train.start_m + self.train.speed_m_s * self.duration_s
            if end >= self.track.visible_length_m:
                raise ValueError(
                    f"train: the camera would run past the end of the track (at {end:.0f} m of "
                    f"track.visible_length_m {self.track.visible_length_m:g} m)"
                )
        return self

    def camera_chainage(self, t):
        """Where along the track the camera is at time(s) t, metres (0 without a train)."""
        if self.train is None:
            return 0.0 * t
        return self.train.start_m + self.train.speed_m_s * t

    @property
    def person_ids(self) -> list[int]:
        return [p.id if p.id is not None else i + 1 for i, p in enumerate(self.people)]

    @property
    def frame_count(self) -> int:
        return max(1, int(round(self.duration_s * self.camera.fps)))

    def with_overrides(self, **changes) -> "Scenario":
        """A copy with nested fields changed, validated again, e.g.
        ``with_overrides(seed=3, camera={"noise_k": 0})``."""
        data = self.model_dump()
        _merge(data, changes)
        return Scenario.model_validate(data)


def _merge(base: dict, changes: dict) -> None:
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            _merge(base[key], value)
        else:
            base[key] = value


def shipped_scenarios() -> list[str]:
    """Names of the scenarios that come with the package."""
    folder = resources.files("fuzzyh_batch.synth") / "scenarios"
    return sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))


def scenario_path(name_or_path: str | Path) -> Path:
    """The file of a shipped scenario name, or the given path if it is a file."""
    text = str(name_or_path)
    candidate = Path(text).expanduser()
    if candidate.suffix in (".yaml", ".yml") or candidate.is_file():
        if not candidate.is_file():
            raise ScenarioError(f"{candidate}: scenario file not found")
        return candidate
    shipped = resources.files("fuzzyh_batch.synth") / "scenarios" / f"{text}.yaml"
    if not shipped.is_file():
        raise ScenarioError(
            f"unknown scenario {text!r}: not a file, and the shipped scenarios are {', '.join(shipped_scenarios())}"
        )
    return Path(str(shipped))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped scenario by name (``paper-site``) or a scenario YAML file by path; any problem
    is a one-line :class:`ScenarioError` naming the file and the key."""
    path = scenario_path(name_or_path)
    try:
        scenario = read_yaml_model(path, Scenario, "scenario", "name, camera, track, scene and people")
    except CalibrationError as exc:
        raise ScenarioError(str(exc)) from None
    return scenario if scenario.name else scenario.model_copy(update={"name": path.stem})
