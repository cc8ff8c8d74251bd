"""Rails from calibration marks: the `static` finder's rails and the other finders' hint.

Both a rail marks file and a calibration file carry ``image_size``, ``gauge_m`` and ``marks``;
either may be given wherever a rail finder takes ``calibration:``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from fuzzyh_batch import yamlfile
from fuzzyh_batch.calibration import Calibration, RailMarks, load_calibration
from fuzzyh_batch.calibration.marks import load_track_marks
from fuzzyh_batch.errors import StageError
from fuzzyh_batch.types import Rails


def load_rail_marks(path: str | Path) -> RailMarks:
    """The rail marks of a marks file or of a calibration file (one-line CalibrationError);
    a calibration file is loaded whole, so that a broken one is reported as such."""
    cal = load_rail_calibration(path)
    return cal.marks if cal is not None else load_track_marks(path)


def load_rail_calibration(path: str | Path) -> Calibration | None:
    """The whole calibration when ``path`` is a calibration file (one-line CalibrationError
    when it is a broken one), None when it is not one (a rail marks file, say)."""
    path = Path(path)
    try:
        data = yamlfile.safe_load(path.read_text())
    except (OSError, yaml.YAMLError):
        return None  # the marks loader words the error
    if isinstance(data, dict) and "matrices" in data:
        return load_calibration(path)
    return None


def check_image_size(marks: RailMarks, frame_width: int, frame_height: int, source: Path | str, stage: str) -> None:
    """Marks are pixel positions: they only fit frames of the size they were made on."""
    if tuple(marks.image_size) != (frame_width, frame_height):
        raise StageError(
            f"{source}: rails {stage!r}: image_size {list(marks.image_size)} in the calibration does not match "
            f"the frames ({frame_width}x{frame_height})"
        )


def rails_from_marks(marks: RailMarks, image_height: int, extend_to_bottom: bool = True, clearance_m: float = 0.0) -> Rails:
    """Polylines through the marks (sorted by row), optionally continued along the line of the
    two nearest marks down to the bottom image row: the track between the camera and the
    first mark is straight enough for the on-track test."""
    ordered = sorted(marks.marks, key=lambda m: m.distance_m, reverse=True)  # top of the image first
    left = np.array([m.left for m in ordered], dtype=np.float64)
    right = np.array([m.right for m in ordered], dtype=np.float64)
    if extend_to_bottom:
        left = _extend_down(left, image_height - 1)
        right = _extend_down(right, image_height - 1)
    return Rails(left, right, gauge_m=marks.gauge_m, clearance_m=clearance_m)


def _extend_down(points: np.ndarray, bottom_v: float) -> np.ndarray:
    (u1, v1), (u2, v2) = points[-2], points[-1]
    if v2 >= bottom_v or v2 <= v1:
        return points
    u_bottom = u2 + (u2 - u1) * (bottom_v - v2) / (v2 - v1)
    return np.vstack([points, [u_bottom, bottom_v]])
