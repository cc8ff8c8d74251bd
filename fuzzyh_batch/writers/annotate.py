"""What the viewers draw over a frame: boxes, labels with distances, rails.

One description of the overlay (:class:`Overlay`), built once per frame by :func:`overlay_for`,
rendered two ways: as Foxglove ``ImageAnnotations`` by the mcap writer and burnt into pixels
by :func:`draw` for the video writer. Colours and label texts live here only, so both outputs
look the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import cv2
import numpy as np

from fuzzyh_batch.errors import StageError
from fuzzyh_batch.types import FrameResult
from fuzzyh_batch.writers.images import stretch_to_8bit

# Colours as RGB in [0, 1] (Foxglove's convention); draw() converts to BGR 0-255.
COLOUR_OFF_TRACK = (1.0, 0.85, 0.0)  # amber: near the track
COLOUR_ON_TRACK = (1.0, 0.15, 0.15)  # red: between the rails (with clearance)
COLOUR_UNKNOWN = (0.3, 0.8, 1.0)  # light blue: frame without rails
COLOUR_RAILS = (0.1, 0.9, 0.3)  # green: the rails the finder found
COLOUR_EXTRAPOLATED = (0.6, 0.85, 0.85)  # pale cyan, dashed: the track it extrapolated beyond them
COLOUR_TEXT_BACKGROUND = (0.0, 0.0, 0.0)

BOX_THICKNESS_PX = 2.0
RAIL_THICKNESS_PX = 2.0
FONT_SIZE_PX = 12.0
RAIL_TOLERANCE_PX = 0.5  # rails are drawn through fewer points, within this of the original
DASH_PX = 3.0  # length of the dashes (and gaps) of the extrapolated track, frame pixels


@dataclass(slots=True)
class Box:
    """One detection as drawn: its box, colour and text lines (top line first)."""

    xyxy: tuple[float, float, float, float]
    on_track: bool | None
    lines: list[str]

    @property
    def colour(self) -> tuple[float, float, float]:
        if self.on_track is None:
            return COLOUR_UNKNOWN
        return COLOUR_ON_TRACK if self.on_track else COLOUR_OFF_TRACK


@dataclass(slots=True)
class Overlay:
    """Everything drawn over one frame."""

    boxes: list[Box] = field(default_factory=list)
    rails: list[np.ndarray] = field(default_factory=list)  # polylines (K, 2) of (u, v): found
    extrapolated: list[np.ndarray] = field(default_factory=list)  # ... and the track beyond, extrapolated


def object_ids(result: FrameResult, tracked: bool = False) -> list[int]:
    """The number of each detection, as every output (csv too) gives it in ``object``: with a
    tracker in the pipeline (``tracked``) its index in the frame (the track id is apart);
    otherwise its track id when the detector gave one, else its index in the frame."""
    if tracked:
        return list(range(len(result.detections)))
    return [int(t) if t >= 0 else i for i, t in enumerate(result.detections.track_id.tolist())]


def track_ids(result: FrameResult) -> list[int | None]:
    """The track id of each detection, None for none."""
    return [int(t) if t >= 0 else None for t in result.detections.track_id.tolist()]


def check_label_estimators(stage: str, chosen: Sequence[str] | None, known: Sequence[str]) -> None:
    """Raise a one-line StageError when ``estimators_in_labels`` names an estimator the
    pipeline does not have (unchecked when the pipeline's names are not known)."""
    if not chosen or not known:
        return
    unknown = [e for e in chosen if e not in known]
    if unknown:
        raise StageError(
            f"{stage}: estimators_in_labels names {', '.join(map(repr, unknown))}, not an estimator of the "
            f"pipeline ({', '.join(known)})"
        )


def format_distance(metres: float) -> str:
    return "-" if not math.isfinite(metres) else f"{metres:.0f} m"


def overlay_for(result: FrameResult, estimators: Sequence[str] | None = None, tracked: bool = False) -> Overlay:
    """The overlay of one frame. ``estimators`` picks whose distances the labels show, in that
    order (None = every estimator of the frame; names missing from the frame are left out).
    With a tracker (``tracked``) a label names the detection's track, ``T7``, or its index in
    the frame, ``#2``, while it has no (confirmed) track."""
    dets = result.detections
    names = list(result.estimates) if estimators is None else [e for e in estimators if e in result.estimates]
    ids = object_ids(result, tracked)
    tracks = track_ids(result) if tracked else [None] * len(dets)
    on_track = result.on_track
    boxes = []
    for i in range(len(dets)):
        name = f"T{tracks[i]}" if tracks[i] is not None else f"#{ids[i]}"
        head = f"{dets.label[i]} {name} {dets.score[i]:.2f}"
        lines = [head] + [f"{n}: {format_distance(result.estimates[n].metres[i])}" for n in names]
        flag = None if on_track is None else bool(on_track[i])
        boxes.append(Box(tuple(float(v) for v in dets.xyxy[i]), flag, lines))
    rails, extrapolated = [], []
    if result.rails is not None:
        found = result.rails.found()
        rails = [simplify(found.left), simplify(found.right)]
        beyond = result.rails.extrapolated_part()
        extrapolated = [] if beyond is None else [simplify(p) for p in beyond]
    return Overlay(boxes, rails, extrapolated)


def simplify(polyline: np.ndarray, tolerance_px: float = RAIL_TOLERANCE_PX) -> np.ndarray:
    """The polyline with the fewest points that stays within the tolerance of it
    (Douglas-Peucker): a rail finder may give a point per image row, a viewer needs a few."""
    pts = np.ascontiguousarray(polyline, dtype=np.float32).reshape(-1, 1, 2)
    return cv2.approxPolyDP(pts, tolerance_px, False).reshape(-1, 2).astype(np.float64)


@dataclass(slots=True)
class LabelPlace:
    """Where a box's text block goes: top-left corner, size, and whether it had to move away
    from the box (then a leader line joins it to the box's top centre)."""

    x: float
    y: float
    width: float
    height: float
    moved: bool
    anchor: tuple[float, float]

    def origins(self, line_height: float) -> list[tuple[float, float]]:
        n = int(round(self.height / line_height))
        return [(self.x, self.y + k * line_height) for k in range(n)]


def layout_labels(
    boxes: Sequence[Box], line_height: float, text_width: Callable[[str], float], image_size: tuple[int, int]
) -> list[LabelPlace]:
    """Text blocks that do not cover each other: far people stand close together in the image,
    so each block tries, in order, above its box, below it, right, left, then further up or
    down in steps of a line, and takes the first place inside the image that covers no box and
    no block placed before; on-track objects and near ones (lower in the image) choose first.
    A block with no free place goes above its box anyway."""
    w_img, h_img = image_size
    order = sorted(range(len(boxes)), key=lambda i: (boxes[i].on_track is not True, -boxes[i].xyxy[3]))
    # blocks may not cover any box (people must stay visible) nor an earlier block
    placed = [tuple(b.xyxy) for b in boxes]
    out: list[LabelPlace | None] = [None] * len(boxes)
    steps = np.arange(1, 12, dtype=np.float64)
    for i in order:
        box = boxes[i]
        x1, y1, x2, y2 = box.xyxy
        w = max((text_width(t) for t in box.lines), default=0.0) + 2.0
        h = len(box.lines) * line_height
        above, below = y1 - h - 2.0, y2 + 2.0
        xs = np.concatenate([[x1, x1, x2 + 3.0, x1 - w - 3.0], np.full(2 * len(steps), x1)])
        ys = np.concatenate([[above, below, y1, y1], above - steps * line_height, below + steps * line_height])
        xs = np.clip(xs, 0.0, max(w_img - w, 0.0))
        p = np.asarray(placed)
        hit = (
            (xs[:, None] < p[None, :, 2]) & (p[None, :, 0] < xs[:, None] + w)
            & (ys[:, None] < p[None, :, 3]) & (p[None, :, 1] < ys[:, None] + h)
        ).any(axis=1)  # fmt: skip
        free = np.nonzero(~hit & (ys >= 0) & (ys + h <= h_img))[0]
        if len(free):
            k = int(free[0])
            x, y, moved = float(xs[k]), float(ys[k]), k >= 4
        else:
            x, y, moved = float(np.clip(x1, 0.0, max(w_img - w, 0.0))), max(above, 0.0), False
        placed.append((x, y, x + w, y + h))
        out[i] = LabelPlace(x, y, w, h, moved, ((x1 + x2) / 2.0, y1))
    return out  # type: ignore[return-value]


def to_display(image: np.ndarray) -> np.ndarray:
    """An 8-bit BGR copy of a frame to draw on (16-bit frames are stretched to 8 bit)."""
    image = stretch_to_8bit(image)
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    if image.shape[2] == 1:
        return cv2.cvtColor(image[:, :, 0], cv2.COLOR_GRAY2BGR)
    return image.copy()


def bgr(rgb: tuple[float, float, float]) -> tuple[int, int, int]:
    return (int(rgb[2] * 255), int(rgb[1] * 255), int(rgb[0] * 255))


def scaled(overlay: Overlay, factor: float) -> Overlay:
    """The overlay for the frame enlarged by ``factor``."""
    if factor == 1.0:
        return overlay
    boxes = [Box(tuple(v * factor for v in b.xyxy), b.on_track, b.lines) for b in overlay.boxes]
    return Overlay(boxes, [r * factor for r in overlay.rails], [r * factor for r in overlay.extrapolated])


def dashes(polyline: np.ndarray, dash_px: float = DASH_PX) -> np.ndarray:
    """A polyline cut into dashes ``dash_px`` long with gaps as long between them:
    (K, 2, 2) start and end points, along the polyline's length."""
    pts = np.asarray(polyline, dtype=np.float64).reshape(-1, 2)
    run = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))]) if len(pts) > 1 else np.zeros(1)
    if run[-1] <= 0:
        return np.zeros((0, 2, 2))
    starts = np.arange(0.0, run[-1], 2.0 * dash_px)
    ends = np.minimum(starts + dash_px, run[-1])
    at = lambda d: np.stack([np.interp(d, run, pts[:, 0]), np.interp(d, run, pts[:, 1])], axis=1)  # noqa: E731
    return np.stack([at(starts), at(ends)], axis=1)


def draw(image: np.ndarray, overlay: Overlay, font_scale: float = 0.4, scale: float = 1.0) -> np.ndarray:
    """The frame as 8-bit BGR with the overlay burnt in (a new array); ``scale`` enlarges the
    frame first (so that labels on a small thermal frame stay readable)."""
    canvas = to_display(image)
    if scale != 1.0:
        h, w = canvas.shape[:2]
        canvas = cv2.resize(canvas, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_LINEAR)
        overlay = scaled(overlay, scale)
    rail_colour = bgr(COLOUR_RAILS)
    for rail in overlay.rails:
        pts = np.round(rail).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(canvas, [pts], False, rail_colour, int(RAIL_THICKNESS_PX), cv2.LINE_AA)
    dash_colour = bgr(COLOUR_EXTRAPOLATED)
    for rail in overlay.extrapolated:
        segments = np.round(dashes(rail, DASH_PX * scale)).astype(np.int32)
        cv2.polylines(canvas, list(segments), False, dash_colour, 1, cv2.LINE_AA)
    font = cv2.FONT_HERSHEY_SIMPLEX
    (_, text_h), baseline = cv2.getTextSize("Ag", font, font_scale, 1)
    line_h = text_h + baseline + 2
    size = (canvas.shape[1], canvas.shape[0])
    places = layout_labels(overlay.boxes, line_h, lambda t: cv2.getTextSize(t, font, font_scale, 1)[0][0], size)
    for box, place in zip(overlay.boxes, places):
        colour = bgr(box.colour)
        x1, y1, x2, y2 = (int(round(v)) for v in box.xyxy)
        cv2.rectangle(canvas, (x1, y1), (x2, y2), colour, int(BOX_THICKNESS_PX), cv2.LINE_AA)
        if place.moved:
            corner = (int(place.x), int(place.y + place.height) if place.y < y1 else int(place.y))
            cv2.line(canvas, corner, (int(place.anchor[0]), int(place.anchor[1])), colour, 1, cv2.LINE_AA)
        for text, (tx, ty) in zip(box.lines, place.origins(line_h)):
            (w, _), _ = cv2.getTextSize(text, font, font_scale, 1)
            org = (int(tx), int(ty))
            cv2.rectangle(canvas, org, (org[0] + w + 2, org[1] + line_h), (0, 0, 0), -1)
            cv2.putText(canvas, text, (org[0] + 1, org[1] + text_h + 1), font, font_scale, colour, 1, cv2.LINE_AA)
    return canvas


# -- the overlay as viewer annotations (Foxglove ImageAnnotations, in protobuf or ROS 2) ------

POINTS, LINE_LOOP, LINE_STRIP, LINE_LIST = 1, 2, 3, 4  # Foxglove PointsAnnotation types
TEXT_COLOUR = (1.0, 1.0, 1.0)  # labels of frames without rails
TEXT_BACKGROUND_ALPHA = 0.6


@dataclass(slots=True)
class PointsItem:
    type: int
    points: list[tuple[float, float]]
    colour: tuple[float, float, float]
    thickness: float


@dataclass(slots=True)
class TextItem:
    position: tuple[float, float]  # bottom-left of the text (Foxglove's anchor), pixels
    text: str
    font_size: float
    colour: tuple[float, float, float]


def viewer_text_width(text: str) -> float:
    """Width of a label in Foxglove's image panel, pixels (its font is about 0.6 em a character)."""
    return 0.6 * FONT_SIZE_PX * len(text)


def annotation_items(overlay: Overlay, image_size: tuple[int, int]) -> tuple[list[PointsItem], list[TextItem]]:
    """The overlay as a viewer draws it: found rails (line strips), the extrapolated track beyond
    them (dashed: a line list), boxes (line loops), leader lines
    to displaced labels (line lists) and one text per label line."""
    points = [PointsItem(LINE_STRIP, [(float(u), float(v)) for u, v in rail], COLOUR_RAILS, RAIL_THICKNESS_PX) for rail in overlay.rails]
    for rail in overlay.extrapolated:  # dashed: pairs of points of a line list
        segments = dashes(rail)
        if len(segments):
            points.append(PointsItem(LINE_LIST, [(float(u), float(v)) for u, v in segments.reshape(-1, 2)], COLOUR_EXTRAPOLATED, 1.0))
    texts = []
    line_height = FONT_SIZE_PX * 1.25
    places = layout_labels(overlay.boxes, line_height, viewer_text_width, image_size)
    for box, place in zip(overlay.boxes, places):
        x1, y1, x2, y2 = box.xyxy
        points.append(PointsItem(LINE_LOOP, [(x1, y1), (x2, y1), (x2, y2), (x1, y2)], box.colour, BOX_THICKNESS_PX))
        if place.moved:
            corner_y = place.y + place.height if place.y < y1 else place.y
            points.append(PointsItem(LINE_LIST, [(place.x, corner_y), place.anchor], box.colour, 1.0))
        colour = TEXT_COLOUR if box.on_track is None else box.colour
        for text, (tx, ty) in zip(box.lines, place.origins(line_height)):
            texts.append(TextItem((tx, ty + FONT_SIZE_PX), text, FONT_SIZE_PX, colour))
    return points, texts
