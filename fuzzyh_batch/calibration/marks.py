"""Rail marks: where each rail crosses the image at a known distance along the track.

The input of calibration. The scenario generator writes it; a user writes it by hand from a
frame of a marked track::

    image_size: [640, 480]
    gauge_m: 1.435
    marks:
      - {distance_m: 400, left: [309.26, 201.26], right: [330.74, 201.26]}
      - {distance_m: 950, left: [315.52, 155.04], right: [324.48, 155.04]}

World coordinates: x across the track (left rail at -gauge/2, right rail at +gauge/2),
y = distance_m along it, measured from the camera's cross-section.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from fuzzyh_batch import yamlfile
from fuzzyh_batch.errors import CalibrationError

Point = tuple[float, float]


class RailMark(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    distance_m: float = Field(gt=0, description="distance along the track from the camera, metres")
    left: Point = Field(description="image point (u, v) of the left rail, pixels")
    right: Point = Field(description="image point (u, v) of the right rail, pixels")

    @field_validator("left", "right")
    @classmethod
    def _finite(cls, p: Point) -> Point:
        if not all(math.isfinite(c) for c in p):
            raise ValueError("coordinates must be finite numbers")
        return p


class RailMarks(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    image_size: tuple[int, int] = Field(description="image width and height, pixels")
    gauge_m: float = Field(1.435, gt=0, description="distance between the rails, metres")
    marks: list[RailMark] = Field(description="rail crossings at known distances")

    def sorted(self) -> "RailMarks":
        return self.model_copy(update={"marks": sorted(self.marks, key=lambda m: m.distance_m)})

    @property
    def distances(self) -> np.ndarray:
        return np.array([m.distance_m for m in self.marks], dtype=np.float64)

    def at(self, distance_m: float, tolerance: float = 1e-6) -> RailMark:
        for m in self.marks:
            if abs(m.distance_m - distance_m) <= tolerance:
                return m
        raise CalibrationError(
            f"no rail mark at {distance_m:g} m; marks at: {', '.join(f'{d:g}' for d in sorted(self.distances))}"
        )

    def image_points(self) -> np.ndarray:
        """(2M, 2) image points: left then right of each mark."""
        return np.array([p for m in self.marks for p in (m.left, m.right)], dtype=np.float64)

    def world_points(self) -> np.ndarray:
        """(2M, 2) track-plane points (x, y) matching :meth:`image_points`."""
        half = self.gauge_m / 2.0
        return np.array([p for m in self.marks for p in ((-half, m.distance_m), (half, m.distance_m))], dtype=np.float64)

    def save(self, path: str | Path) -> None:
        data = {
            "image_size": list(self.image_size),
            "gauge_m": float(self.gauge_m),
            "marks": [
                {
                    "distance_m": float(m.distance_m),
                    "left": [round(float(c), 4) for c in m.left],
                    "right": [round(float(c), 4) for c in m.right],
                }
                for m in self.marks
            ],
        }
        Path(path).write_text(yaml.safe_dump(data, sort_keys=False, default_flow_style=None))


def read_yaml_mapping(path: str | Path, what: str, keys: str) -> dict:
    """A YAML file that must hold a mapping; any problem is a one-line CalibrationError naming
    the file (``what``/``keys`` word the messages)."""
    path = Path(path)
    try:
        data = yamlfile.safe_load(path.read_text())
    except OSError as exc:
        raise CalibrationError(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise CalibrationError(f"{path}: not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise CalibrationError(f"{path}: a {what} file is a mapping with {keys}")
    return data


def validate_mapping(data: dict, model: type[BaseModel], source: str | Path):
    """``model`` validated from ``data``; the first problem is a one-line CalibrationError
    naming the source and the key."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"])
        raise CalibrationError(f"{source}: {where}: {err['msg']}") from None


def read_yaml_model(path: str | Path, model: type[BaseModel], what: str, keys: str):
    """Read a YAML mapping and validate it with ``model``; any problem is a one-line
    CalibrationError naming the file and the key (``what``/``keys`` word the messages)."""
    return validate_mapping(read_yaml_mapping(path, what, keys), model, path)


def load_marks(path: str | Path) -> RailMarks:
    """Read a rail marks file; any problem is a one-line :class:`CalibrationError`."""
    return read_yaml_model(path, RailMarks, "rail marks", "image_size, gauge_m and marks")


class _MarksOfAnyFile(RailMarks):
    """The marks part of a marks file or of a calibration file (its other keys ignored)."""

    model_config = ConfigDict(extra="ignore", frozen=True)


def load_track_marks(path: str | Path) -> RailMarks:
    """The rail marks of a rail marks file or of a calibration file (both carry image_size,
    gauge_m and marks); at least two marks. Any problem is a one-line CalibrationError."""
    view = read_yaml_model(path, _MarksOfAnyFile, "rail marks or calibration", "image_size, gauge_m and marks")
    if len(view.marks) < 2:
        raise CalibrationError(f"{path}: marks: at least two rail marks are needed, found {len(view.marks)}")
    return RailMarks.model_validate(view.model_dump())
