"""Long range: look closer at the far part of the track.

At 400-1000 m a person is a few pixels tall. The detector runs once on the whole frame and
again on enlarged crops: the region around the far part of the rails (from the previous
frame's rails, or from the calibration marks) or a grid of tiles. Boxes found in a crop are
mapped back to the frame; those cut by an inner crop border are dropped (the neighbouring
crop or the full frame sees them whole) and duplicates are merged by class-aware NMS.
"""

from __future__ import annotations

from typing import Callable, Literal

import cv2
import numpy as np
from pydantic import Field, field_validator, model_validator

from fuzzyh_batch.calibration.marks import RailMarks
from fuzzyh_batch.detectors.boxes import merge
from fuzzyh_batch.detectors.track import MarksFile, TrackProfile, load_track_marks
from fuzzyh_batch.params import StageParams
from fuzzyh_batch.types import Detections, Rails

# detect_array(image, origin, scale) -> Detections in frame pixels, where ``image`` is the crop
# of the frame starting at frame pixel ``origin`` enlarged ``scale`` times (see boxes.to_frame).
ArrayDetector = Callable[[np.ndarray, tuple[float, float], float], Detections]

Box = tuple[int, int, int, int]  # x0, y0, x1, y1 in frame pixels, x1/y1 exclusive


class LongRangeParams(StageParams):
    mode: Literal["off", "rails", "calibration", "tiles"] = Field(
        "off",
        description="where to look closer: off; rails = around the far part of the frame's rails (the last found) "
        "(the calibration marks until rails are found, if given); calibration = around the far part of the "
        "rails given by the calibration marks; tiles = a grid of tiles over a band of rows",
    )
    scale: float = Field(3.0, ge=1.0, le=10.0, description="enlargement of each crop before detection (factor)")
    calibration: MarksFile | None = Field(
        None, description="rail marks or calibration file (for mode calibration, and rails before rails are found)"
    )
    max_gauge_px: float = Field(
        24.0, gt=0, description="rails/calibration: the far part of the track is where the rails are at most this many pixels apart"
    )
    min_gauge_px: float = Field(
        1.5, ge=0, description="rails/calibration: the far part ends where the rails are this many pixels apart (short of the horizon)"
    )
    margin_m: float = Field(
        4.0, ge=0, description="rails/calibration: crop margin beyond each rail, metres (converted with the gauge at that row)"
    )
    headroom_m: float = Field(
        2.5, ge=0, description="rails/calibration: crop margin above the farthest rail row, metres (room for a person standing there)"
    )
    min_crop_px: int = Field(64, ge=8, description="rails/calibration: least width and height of the crop, frame pixels")
    tiles: tuple[int, int] = Field((3, 2), description="tiles: columns and rows of the tile grid")
    tile_overlap: float = Field(0.2, ge=0.0, lt=1.0, description="tiles: overlap of neighbouring tiles, fraction of a tile")
    tile_band: tuple[float, float] = Field(
        (0.0, 1.0), description="tiles: the band of rows to tile, from and to, fractions of the image height"
    )
    merge_iou: float = Field(0.5, gt=0.0, le=1.0, description="boxes of the same label overlapping more than this are duplicates (IoU)")

    @field_validator("tiles")
    @classmethod
    def _positive_tiles(cls, value):
        if min(value) < 1:
            raise ValueError("tiles must be at least 1 column and 1 row")
        return value

    @field_validator("tile_band")
    @classmethod
    def _ordered_band(cls, value):
        if not 0.0 <= value[0] < value[1] <= 1.0:
            raise ValueError("tile_band must be [from, to] with 0 <= from < to <= 1")
        return value

    @model_validator(mode="after")
    def _calibration_when_needed(self):
        if self.mode == "calibration" and self.calibration is None:
            raise ValueError("long_range.calibration is required when long_range.mode is calibration")
        return self


class LongRange:
    """Runs a detector on the full frame and on enlarged crops, and merges the boxes."""

    def __init__(self, params: LongRangeParams, marks: RailMarks | None = None):
        self.params = params
        if marks is None and params.calibration is not None:
            marks = load_track_marks(params.calibration)
        self.marks_profile = TrackProfile.from_marks(marks) if marks is not None else None

    @property
    def enabled(self) -> bool:
        return self.params.mode != "off"

    def regions(self, image_shape: tuple[int, ...], rails_hint: Rails | None) -> list[Box]:
        """The crops to look closer at in a frame of this shape."""
        height, width = image_shape[:2]
        p = self.params
        if p.mode == "tiles":
            return tile_grid(width, height, p.tiles, p.tile_overlap, p.tile_band)
        profile = None
        if p.mode == "rails" and rails_hint is not None:
            profile = TrackProfile(rails_hint)
        elif p.mode in ("rails", "calibration"):
            profile = self.marks_profile
        if profile is None:
            return []
        box = far_track_box(profile, width, height, p)
        return [] if box is None else [box]

    def detect(self, image: np.ndarray, rails_hint: Rails | None, full: Detections, detect_array: ArrayDetector) -> Detections:
        """``full`` (the detections of the whole frame) merged with those of the enlarged crops."""
        if not self.enabled:
            return full
        height, width = image.shape[:2]
        parts = [full]
        scale = self.params.scale
        for x0, y0, x1, y1 in self.regions(image.shape, rails_hint):
            crop = image[y0:y1, x0:x1]
            size = (max(1, round((x1 - x0) * scale)), max(1, round((y1 - y0) * scale)))
            enlarged = cv2.resize(crop, size, interpolation=cv2.INTER_LINEAR)
            found = detect_array(enlarged, (float(x0), float(y0)), size[0] / (x1 - x0))
            parts.append(_uncut(found, (x0, y0, x1, y1), width, height))
        return merge(parts, self.params.merge_iou)


def far_track_box(profile: TrackProfile, width: int, height: int, p: LongRangeParams) -> Box | None:
    """The crop around the rails where they are between ``min_gauge_px`` and ``max_gauge_px``
    apart, widened by ``margin_m`` each side and ``headroom_m`` above; None if no row qualifies."""
    rows = np.arange(-height, 2 * height, dtype=np.float64)
    ul, ur = profile.u_at(rows)
    gauge = ur - ul
    far = (gauge >= max(p.min_gauge_px, 1e-6)) & (gauge <= p.max_gauge_px)
    if not far.any():
        return None
    rows, ul, ur, gauge = rows[far], ul[far], ur[far], gauge[far]
    per_m = gauge / profile.gauge_m  # pixels per metre at each row
    x0 = float(np.min(ul - p.margin_m * per_m))
    x1 = float(np.max(ur + p.margin_m * per_m))
    top = int(np.argmin(rows))
    y0 = float(rows[top] - p.headroom_m * per_m[top])
    y1 = float(rows.max() + 1)
    x0, x1 = _at_least(x0, x1, p.min_crop_px)
    y0, y1 = _at_least(y0, y1, p.min_crop_px)
    box = (max(0, int(np.floor(x0))), max(0, int(np.floor(y0))), min(width, int(np.ceil(x1))), min(height, int(np.ceil(y1))))
    if box[2] - box[0] < 2 or box[3] - box[1] < 2:
        return None
    return box


def tile_grid(width: int, height: int, tiles: tuple[int, int], overlap: float, band: tuple[float, float]) -> list[Box]:
    """Tiles covering the band of rows, ``tiles`` = (columns, rows), overlapping by ``overlap``."""
    cols, rows = tiles
    top, bottom = band[0] * height, band[1] * height
    return [
        (x0, y0, x1, y1)
        for y0, y1 in _spans(top, bottom, rows, overlap)
        for x0, x1 in _spans(0.0, float(width), cols, overlap)
    ]


def _spans(start: float, stop: float, count: int, overlap: float) -> list[tuple[int, int]]:
    # count spans of length L with step L * (1 - overlap) exactly covering [start, stop].
    length = (stop - start) / (count - (count - 1) * overlap)
    step = length * (1.0 - overlap)
    return [(int(np.floor(start + i * step)), int(np.ceil(min(stop, start + i * step + length)))) for i in range(count)]


def _at_least(a: float, b: float, size: float) -> tuple[float, float]:
    if b - a >= size:
        return a, b
    centre = (a + b) / 2.0
    return centre - size / 2.0, centre + size / 2.0


def _uncut(dets: Detections, box: Box, width: int, height: int, tolerance: float = 1.0) -> Detections:
    """Drop boxes touching a crop border that is inside the frame: they are cut off."""
    if len(dets) == 0:
        return dets
    x0, y0, x1, y1 = box
    xyxy = dets.xyxy
    cut = np.zeros(len(dets), dtype=bool)
    if x0 > 0:
        cut |= xyxy[:, 0] <= x0 + tolerance
    if y0 > 0:
        cut |= xyxy[:, 1] <= y0 + tolerance
    if x1 < width:
        cut |= xyxy[:, 2] >= x1 - tolerance
    if y1 < height:
        cut |= xyxy[:, 3] >= y1 - tolerance
    return dets[~cut]
