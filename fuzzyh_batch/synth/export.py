"""Writing a rendered scenario to files: video, ROS 2 bag (MCAP), ROS 1 bag, truth.csv and
camera.csv, marks.yaml. Each frame is rendered once and handed to every sink."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Callable, Iterable

import cv2
import numpy as np
import yaml

from fuzzyh_batch.errors import FuzzyhError
from fuzzyh_batch.synth.render import Renderer
from fuzzyh_batch.types import Frame

TRUTH_COLUMNS = [
    "recording", "frame", "timestamp_s", "object", "distance_m", "lateral_m", "x1", "y1", "x2", "y2", "foot_u", "foot_v",
    "pitch_offset_px",
]  # fmt: skip
CAMERA_COLUMNS = ["recording", "frame", "timestamp_s", "chainage_m", "pitch_offset_px"]
FORMATS = ("video", "mkv", "mcap", "bag", "truth", "marks", "preview")
DEFAULT_FORMATS = ("video", "mcap", "bag", "truth", "marks", "preview")
DEFAULT_TOPIC = "/thermal/image_raw"
CAMERA_NAME = "camera.csv"  # written beside truth.csv
FRAME_ID = "thermal_camera"
# bag message times: this instant (2025-01-01T00:00:00Z) plus the frame's time in the recording
BAG_EPOCH_NS = 1_735_689_600 * 1_000_000_000


class ExportError(FuzzyhError):
    """An output file cannot be written."""


class TruthCsv:
    """truth.csv (every person in every frame, with the frame's pitch offset) and camera.csv
    (every frame: where the camera is along the track and its pitch offset against the
    calibration, so that a pitch estimate can be scored on frames without people too)."""

    def __init__(self, path: Path, renderer: Renderer, decimals: int = 4):
        self.renderer = renderer
        self.decimals = decimals
        self._files = [open(path, "w", newline=""), open(path.with_name(CAMERA_NAME), "w", newline="")]
        self._csv, self._camera = (csv.writer(f) for f in self._files)
        self._csv.writerow(TRUTH_COLUMNS)
        self._camera.writerow(CAMERA_COLUMNS)

    def write(self, frame: Frame) -> None:
        d = self.decimals
        r = self.renderer
        pitch = f"{r.pitch_offset_px(frame.index):.{d}f}"
        stamp = f"{frame.timestamp_s:.6f}"
        self._camera.writerow([frame.recording, frame.index, stamp, f"{r.chainage(frame.index):.{d}f}", pitch])
        for obj in r.truth(frame.index):
            x1, y1, x2, y2 = obj.box
            self._csv.writerow(
                [frame.recording, frame.index, stamp, obj.object_id, f"{obj.distance_m:.{d}f}", f"{obj.lateral_m:.{d}f}"]
                + [f"{c:.{d}f}" for c in (x1, y1, x2, y2, obj.foot[0], obj.foot[1])]
                + [pitch]
            )

    def close(self) -> None:
        for f in self._files:
            f.close()


class VideoFile:
    """The 8-bit image of each frame (16-bit scenarios: the normalised image) in a video file:
    MP4 (MPEG-4 part 2, lossy: it smooths the sensor noise) or, with ``lossless``, Matroska
    with FFV1 (every pixel as rendered)."""

    def __init__(self, path: Path, renderer: Renderer, lossless: bool = False):
        w, h = renderer.image_size
        fourcc = cv2.VideoWriter_fourcc(*("FFV1" if lossless else "mp4v"))
        self._writer = cv2.VideoWriter(str(path), fourcc, renderer.fps, (w, h), isColor=False)
        if not self._writer.isOpened():
            codec = "FFV1" if lossless else "mp4v"
            raise ExportError(f"{path}: OpenCV cannot write this video here (no {codec} encoder)")

    def write(self, frame: Frame) -> None:
        self._writer.write(frame.image)

    def close(self) -> None:
        self._writer.release()


def _image_fields(frame: Frame) -> dict:
    pixels = frame.raw if frame.raw is not None else frame.image
    h, w = pixels.shape[:2]
    if pixels.dtype == np.uint16:
        data = pixels.astype("<u2").view(np.uint8).reshape(-1)
        return dict(height=h, width=w, encoding="mono16", is_bigendian=0, step=w * 2, data=data)
    return dict(height=h, width=w, encoding="mono8", is_bigendian=0, step=w, data=np.ascontiguousarray(pixels).reshape(-1))


def _stamp(frame: Frame) -> int:
    return BAG_EPOCH_NS + frame.timestamp_ns


class Ros2Bag:
    """A rosbag2 folder in MCAP storage with ``sensor_msgs/msg/Image`` messages (mono8 or
    mono16: the raw counts of 16-bit scenarios)."""

    def __init__(self, path: Path, renderer: Renderer, topic: str = DEFAULT_TOPIC):
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        self.typestore = get_typestore(Stores.ROS2_HUMBLE)
        self.Image = self.typestore.types["sensor_msgs/msg/Image"]
        self.Header = self.typestore.types["std_msgs/msg/Header"]
        self.Time = self.typestore.types["builtin_interfaces/msg/Time"]
        self._writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._conn = self._writer.add_connection(topic, self.Image.__msgtype__, typestore=self.typestore)

    def write(self, frame: Frame) -> None:
        ns = _stamp(frame)
        header = self.Header(stamp=self.Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id=FRAME_ID)
        msg = self.Image(header=header, **_image_fields(frame))
        self._writer.write(self._conn, ns, self.typestore.serialize_cdr(msg, self.Image.__msgtype__))

    def close(self) -> None:
        self._writer.close()


class Ros1Bag:
    """A ROS 1 bag with ``sensor_msgs/Image`` messages."""

    def __init__(self, path: Path, renderer: Renderer, topic: str = DEFAULT_TOPIC):
        from rosbags.rosbag1 import Writer
        from rosbags.typesys import Stores, get_typestore

        self.typestore = get_typestore(Stores.ROS1_NOETIC)
        self.Image = self.typestore.types["sensor_msgs/msg/Image"]
        self.Header = self.typestore.types["std_msgs/msg/Header"]
        self.Time = self.typestore.types["builtin_interfaces/msg/Time"]
        self._writer = Writer(path)
        self._writer.open()
        self._conn = self._writer.add_connection(topic, self.Image.__msgtype__, typestore=self.typestore)

    def write(self, frame: Frame) -> None:
        ns = _stamp(frame)
        header = self.Header(
            seq=frame.index, stamp=self.Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id=FRAME_ID
        )
        msg = self.Image(header=header, **_image_fields(frame))
        self._writer.write(self._conn, ns, self.typestore.serialize_ros1(msg, self.Image.__msgtype__))

    def close(self) -> None:
        self._writer.close()


def preview(renderer: Renderer, index: int = 0) -> np.ndarray:
    """Frame ``index`` with what the truth says is in it: the rails (red), the rail marks
    (yellow) and every person's box and foot point (green); on the left the whole frame at 2x,
    on the right the far track (the marks from 350 m and the people) enlarged, labelled."""
    frame = renderer.frame(index)
    rails, marks, truth = renderer.rails(index), renderer.marks().marks, renderer.truth(index)
    overview = _annotated(frame.image, 2.0, (0, 0), rails, marks, truth, labels=False)
    w, h = renderer.image_size
    far = [p for m in marks if m.distance_m >= 350 for p in (m.left, m.right)]
    far += [(b[0], b[1]) for b in (o.box for o in truth)] + [(b[2], b[3]) for b in (o.box for o in truth)]
    if not far:
        return overview
    pts = np.array(far)
    x0, y0 = max(int(pts[:, 0].min()) - 12, 0), max(int(pts[:, 1].min()) - 12, 0)
    x1, y1 = min(int(pts[:, 0].max()) + 13, w), min(int(pts[:, 1].max()) + 13, h)
    zoom = max(2.0, min(12.0, overview.shape[0] / (y1 - y0), 1.5 * overview.shape[1] / (x1 - x0)))
    detail = _annotated(frame.image[y0:y1, x0:x1], zoom, (x0, y0), rails, marks, truth, labels=True)
    canvas = np.zeros((max(overview.shape[0], detail.shape[0]), overview.shape[1] + 8 + detail.shape[1], 3), np.uint8)
    canvas[: overview.shape[0], : overview.shape[1]] = overview
    canvas[: detail.shape[0], overview.shape[1] + 8 :] = detail
    return canvas


def _annotated(image, scale, origin, rails, marks, truth, labels: bool) -> np.ndarray:
    out = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    out = cv2.cvtColor(out, cv2.COLOR_GRAY2BGR)
    ox, oy = origin

    def px(u, v):  # pixel-centre image coordinates -> this picture, in 1/16 px for cv2's shift
        return (int(round(((u - ox) + 0.5) * scale * 16 - 8)), int(round(((v - oy) + 0.5) * scale * 16 - 8)))

    def text(s, at, colour):
        cv2.putText(out, s, at, cv2.FONT_HERSHEY_PLAIN, 0.9, colour, 1, cv2.LINE_AA)

    if rails is not None:
        for line in (rails.left, rails.right):
            cv2.polylines(out, [np.array([px(u, v) for u, v in line], np.int32)], False, (0, 0, 255), 1, cv2.LINE_AA, shift=4)
    for m in marks:
        for u, v in (m.left, m.right):
            cv2.circle(out, px(u, v), 2 * 16, (0, 220, 255), 1, cv2.LINE_AA, shift=4)
        if labels and m.distance_m >= 350 and m.distance_m % 100 in (0, 50) and (m.distance_m % 100 == 0 or m.distance_m == 950):
            x, y = px(m.left[0], m.left[1])
            text(f"{m.distance_m:g}", (x // 16 - 34, y // 16 + 4), (0, 220, 255))
    for obj in truth:
        x1, y1, x2, y2 = obj.box
        cv2.rectangle(out, px(x1 - 0.5, y1 - 0.5), px(x2 - 0.5, y2 - 0.5), (0, 255, 0), 1, cv2.LINE_AA, shift=4)
        cv2.circle(out, px(*obj.foot), 16 * 2, (0, 255, 0), -1, cv2.LINE_AA, shift=4)
        if labels:
            x, y = px(x2, y1)
            text(f"{obj.object_id}: {obj.distance_m:.0f} m", (x // 16 + 4, y // 16 + 8), (0, 255, 0))
    return out


def output_names(name: str) -> dict[str, str]:
    """File (or folder) name of each format in the output folder."""
    return {"preview": f"{name}_preview.png", "video": f"{name}.mp4", "mkv": f"{name}.mkv", "mcap": f"{name}_ros2", "bag": f"{name}.bag", "truth": "truth.csv", "marks": "marks.yaml"}


def export(
    renderer: Renderer,
    out_dir: str | Path,
    formats: Iterable[str] = DEFAULT_FORMATS,
    *,
    topic: str = DEFAULT_TOPIC,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Path]:
    """Render every frame once and write the chosen formats into ``out_dir``; returns format ->
    path. Existing outputs of the same names are replaced."""
    out_dir = Path(out_dir)
    formats = list(dict.fromkeys(formats))
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ExportError(f"unknown output format {unknown[0]!r}; formats: {', '.join(FORMATS)}")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ExportError(f"{out_dir}: cannot create the output folder: {exc.strerror or exc}") from None
    names = output_names(renderer.recording)
    paths = {f: out_dir / names[f] for f in formats}
    for f, p in paths.items():
        _remove(p)
    if "truth" in paths:
        _remove(paths["truth"].with_name(CAMERA_NAME))
    if "marks" in paths:
        renderer.marks().save(paths["marks"])
    if "preview" in paths:
        cv2.imwrite(str(paths["preview"]), preview(renderer, 0))
    sinks = []
    try:
        makers = {
            "video": VideoFile,
            "mkv": lambda p, r: VideoFile(p, r, lossless=True),
            "truth": TruthCsv,
            "mcap": lambda p, r: Ros2Bag(p, r, topic),
            "bag": lambda p, r: Ros1Bag(p, r, topic),
        }
        for f in formats:
            if f in makers:
                sinks.append(makers[f](paths[f], renderer))
        for frame in renderer:
            for sink in sinks:
                sink.write(frame)
            if progress is not None:
                progress(1)
    except OSError as exc:
        raise ExportError(f"{out_dir}: cannot write: {exc.strerror or exc}") from None
    finally:
        for sink in sinks:
            sink.close()
    if "truth" in paths:
        paths["camera"] = paths["truth"].with_name(CAMERA_NAME)
    scenario_copy = out_dir / "scenario.yaml"
    scenario_copy.write_text(yaml.safe_dump(renderer.scenario.model_dump(mode="json"), sort_keys=False))
    paths["scenario"] = scenario_copy
    return paths


def _remove(path: Path) -> None:
    if path.is_dir():
        for child in sorted(path.rglob("*"), reverse=True):
            child.rmdir() if child.is_dir() else child.unlink()
        path.rmdir()
    elif path.exists():
        path.unlink()
