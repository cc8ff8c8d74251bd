"""Parameters of the built-in trackers (kept apart from the trackers, so that listing and
validating a pipeline does not import the numerical libraries the tracking itself uses)."""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, field_validator

from fuzzyh_batch.estimators.ground import CalibrationFile, known_matrix
from fuzzyh_batch.params import StageParams


def _pair(value: tuple[float, float]) -> tuple[float, float]:
    if any(not (v > 0 and math.isfinite(v)) for v in value):
        raise ValueError("both values must be positive numbers")
    return value


PositivePair = Annotated[tuple[float, float], AfterValidator(_pair)]


class SmoothingParams(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = Field(True, description="smooth the distances at the end of the recording (false: smoothed = raw)")
    accel_mps2: float = Field(
        0.5, gt=0, description="how fast a track's rate of change of distance may change, m/s^2 (white-noise "
        "acceleration of the constant-velocity model; smaller smooths more)",
    )
    noise_window_s: float = Field(
        1.0, gt=0, description="the first estimate of the measurement noise (refined from the residuals after) is each track's spread about its "
        "running median over this many seconds",
    )
    min_relative_noise: float = Field(1e-4, gt=0, description="floor of the measurement noise, relative to distance")
    tail_dof: float = Field(
        1.0, gt=0, description="degrees of freedom of the Student-t measurement noise each hit is weighed by (1: Cauchy, "
        "a run of wild estimates on one side pulls least; large: Gaussian, the mean of the estimates)",
    )
    max_gap_s: float = Field(
        1.0, ge=0, description="hits without a distance get a smoothed one only inside gaps up to this long, seconds",
    )
    iterations: int = Field(
        20, ge=1, le=100, description="most Gauss-Newton / reweighting passes (they stop earlier once the noise scale settles)",
    )
    initial_rate_mps: float = Field(
        50.0, gt=0, description="prior standard deviation of a track's rate of change of distance, m/s (keeps short tracks solvable)",
    )


class GroundTrackerParams(StageParams):
    calibration: CalibrationFile | None = Field(
        None, description="calibration file (YAML): tracks in metres on the track plane; without it, in image pixels",
    )
    matrix: str | None = Field(None, description="calibration matrix to map foot points with (default: the full-range one)")
    foot_sigma_px: PositivePair = Field(
        (1.0, 3.0), description="uncertainty of a foot point, pixels: column, row (the row also carries the camera's pitch jitter)",
    )
    pitch_shift_px: float = Field(
        15.0, ge=0, description="largest row shift of the whole image from one frame to the next (camera pitch) that the "
        "tracker estimates from its tracks and removes before association, pixels; 0: none",
    )
    accel_mps2: float = Field(
        1.0, gt=0, description="white-noise acceleration of a track's constant-velocity model, m/s^2 (people and the train's own speed changes)",
    )
    initial_speed_mps: PositivePair = Field(
        (3.0, 40.0), description="standard deviation of a new track's unknown velocity, m/s: across, along the track (the train's speed)",
    )
    gate: float = Field(
        16.0, gt=0, description="association gate: squared Mahalanobis distance (chi-square with 2 degrees of freedom; 16 keeps 99.97 %)",
    )
    confirm_hits: int = Field(3, ge=1, description="hits that confirm a track (it gets its id then)")
    tentative_misses: int = Field(2, ge=1, description="a tentative track is dropped after this many frames in a row without a hit")
    max_age_s: float = Field(2.5, ge=0, description="a confirmed track is kept this long without a hit (occlusions), seconds")
    object_width_m: float = Field(
        0.7, gt=0, description="the widest one object is, m: a wider box (two people merged in the image) gets the excess "
        "as uncertainty of its column",
    )
    object_height_m: float = Field(
        1.75, gt=0, description="without a calibration: the object height that scales metres to pixels (box height / this)",
    )
    closing_speed_from: str | None = Field(
        None, description="estimator whose smoothed distances give closing_speed_mps and time_to_reach_s (null: the first in pipeline order)",
    )
    smoothing: SmoothingParams = Field(default_factory=SmoothingParams, description="offline smoothing of each track's distances")

    _known = field_validator("matrix")(known_matrix)
