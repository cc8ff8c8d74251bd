"""Crops of objects cut from a recording by frame number, in one pass over it.

A crop is a window around the object's box, a few box heights tall (never less than
``MIN_WINDOW_PX``), scaled to ``CROP_HEIGHT_PX`` rows with nearest-neighbour pixels (a 6 px person
at a distance becomes a figure of about 30 px whose real pixels stay visible), with the box
drawn just outside the object and the rails of that frame drawn half-transparent.

The recording is read once with the run's own reader (its parameters from the manifest, so
that frame numbers and pixels are those the detectors saw); every crop wanted from a frame is
cut when the frame goes by, and reading stops after the last frame wanted. The rails are those
the run found: read from the recording's MCAP annotations when the run wrote one, else found
again by the run's rail finder, fed every frame as in the run (a rail finder follows the rails
from frame to frame, so a frame on its own may give other rails).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Sequence

import cv2
import numpy as np

from fuzzyh_batch.types import Frame
from fuzzyh_batch.writers import annotate

CROP_HEIGHT_PX = 180
CONTEXT_HEIGHTS = 4.0  # window height in object heights
MIN_WINDOW_PX = 32
ASPECT = 4.0 / 3.0
RAILS_ALPHA = 0.6
JPEG_QUALITY = 88
BOX_MARGIN_PX = 2  # the box is drawn this far (output pixels) outside the object


@dataclass(frozen=True)
class CropRequest:
    """One crop wanted: ``key`` names it for the caller; ``on_track`` colours the box."""

    key: tuple
    frame: int
    xyxy: tuple[float, float, float, float]
    on_track: bool | None = None


@dataclass
class Crop:
    jpeg: bytes
    width: int
    height: int
    frame: int
    timestamp_ns: int
    rails_drawn: bool
    scale: float


RailsFor = Callable[[Frame], Sequence[np.ndarray] | None]


def crop_window(xyxy: Sequence[float], width: int, height: int) -> tuple[int, int, int, int]:
    """The window (x0, y0, x1, y1), pixel edges, around a box: ``CONTEXT_HEIGHTS`` box heights
    tall (at least ``MIN_WINDOW_PX``, at most the frame), ``ASPECT`` times as wide, centred on
    the box and moved inside the frame."""
    x1, y1, x2, y2 = (float(v) for v in xyxy)
    box_h = max(y2 - y1, 1.0)
    win_h = int(min(max(MIN_WINDOW_PX, math.ceil(CONTEXT_HEIGHTS * box_h)), height))
    win_w = int(min(max(math.ceil(win_h * ASPECT), math.ceil(x2 - x1) + 4), width))
    cx, cy = (x1 + x2) / 2.0, (y1 + y2) / 2.0
    x0 = int(np.clip(round(cx - win_w / 2.0), 0, width - win_w))
    y0 = int(np.clip(round(cy - win_h / 2.0), 0, height - win_h))
    return x0, y0, x0 + win_w, y0 + win_h


def render_crop(image: np.ndarray, request: CropRequest, rails: Sequence[np.ndarray] | None) -> tuple[np.ndarray, float]:
    """The crop as 8-bit BGR (box and rails drawn) and its scale (output px per frame px)."""
    height, width = image.shape[:2]
    x0, y0, x1, y1 = crop_window(request.xyxy, width, height)
    window = annotate.to_display(image[y0:y1, x0:x1])
    scale = CROP_HEIGHT_PX / (y1 - y0)
    size = (max(1, round((x1 - x0) * scale)), CROP_HEIGHT_PX)
    interpolation = cv2.INTER_NEAREST if scale >= 2.0 else cv2.INTER_AREA
    out = cv2.resize(window, size, interpolation=interpolation)
    if rails:
        overlay = out.copy()
        colour = annotate.bgr(annotate.COLOUR_RAILS)
        for rail in rails:
            pts = np.round((np.asarray(rail, dtype=np.float64) - (x0, y0)) * scale).astype(np.int32)
            cv2.polylines(overlay, [pts.reshape(-1, 1, 2)], False, colour, 1, cv2.LINE_AA)
        out = cv2.addWeighted(overlay, RAILS_ALPHA, out, 1.0 - RAILS_ALPHA, 0.0)
    bx1, by1, bx2, by2 = request.xyxy
    m = BOX_MARGIN_PX
    top_left = (int(math.floor((bx1 - x0) * scale)) - m, int(math.floor((by1 - y0) * scale)) - m)
    bottom_right = (int(math.ceil((bx2 - x0) * scale)) + m, int(math.ceil((by2 - y0) * scale)) + m)
    box = annotate.Box(tuple(request.xyxy), request.on_track, [])
    cv2.rectangle(out, top_left, bottom_right, annotate.bgr(box.colour), 1, cv2.LINE_AA)
    return out, scale


def cut_crops(frames: Iterable[Frame], requests: Sequence[CropRequest], rails_for: RailsFor | None = None) -> dict[tuple, Crop]:
    """Every requested crop, cut in one pass over ``frames``; stops after the last frame
    wanted. ``rails_for`` is called for EVERY frame up to then (a rail finder must see them
    all) and gives the rails to draw, or None. A frame the recording does not have leaves
    its crops out."""
    by_frame: dict[int, list[CropRequest]] = {}
    for r in requests:
        by_frame.setdefault(int(r.frame), []).append(r)
    if not by_frame:
        return {}
    last = max(by_frame)
    out: dict[tuple, Crop] = {}
    for frame in frames:
        rails = rails_for(frame) if rails_for is not None else None
        wanted = by_frame.get(frame.index)
        if wanted:
            for r in wanted:
                image, scale = render_crop(frame.image, r, rails)
                ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
                if ok:
                    out[r.key] = Crop(buf.tobytes(), image.shape[1], image.shape[0], frame.index, frame.timestamp_ns, bool(rails), scale)
        if frame.index >= last:
            break
    return out


class McapRails:
    """The rails the run drew in each frame of its MCAP (the line strips of the
    ``/camera/annotations`` messages), looked up by the frame's timestamp; a message is
    decoded only when its frame is asked for."""

    def __init__(self, path: Path):
        from mcap.reader import make_reader

        from fuzzyh_batch.writers.mcap_writer import TOPIC_ANNOTATIONS

        self._raw: dict[int, bytes] = {}
        with open(path, "rb") as f:
            for _schema, _channel, message in make_reader(f).iter_messages(topics=[TOPIC_ANNOTATIONS]):
                self._raw[message.log_time] = message.data

    def __call__(self, frame: Frame) -> list[np.ndarray] | None:
        from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations

        from google.protobuf.message import DecodeError

        data = self._raw.get(frame.timestamp_ns)
        if data is None:
            return None
        try:
            msg = ImageAnnotations.FromString(data)
        except DecodeError:  # not the mcap writer's annotations: no rails rather than no page
            return None
        return [
            np.array([(p.x, p.y) for p in item.points], dtype=np.float64)
            for item in msg.points
            if item.type == annotate.LINE_STRIP and len(item.points) >= 2
        ]
