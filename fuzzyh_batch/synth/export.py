"""Writing a rendered scenario to files: video, ROS 2 bag (MCAP), ROS 1 bag, truth.csv,
marks.yaml. Each frame is rendered once and handed to every sink."""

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

TRUTH_COLUMNS = ["recording", "frame", "timestamp_s", "object", "distance_m", "lateral_m", "x1", "y1", "x2", "y2", "foot_u", "foot_v"]
FORMATS = ("video", "mkv", "mcap", "bag", "truth", "marks")
DEFAULT_FORMATS = ("video", "mcap", "bag", "truth", "marks")
DEFAULT_TOPIC = "/thermal/image_raw"
FRAME_ID = "thermal_camera"
# bag message times: this instant (2025-01-01T00:00:00Z) plus the frame's time in the recording
BAG_EPOCH_NS = 1_735_689_600 * 1_000_000_000


class ExportError(FuzzyhError):
    """An output file cannot be written."""


class TruthCsv:
    def __init__(self, path: Path, renderer: Renderer, decimals: int = 4):
        self.renderer = renderer
        self.decimals = decimals
        self._file = open(path, "w", newline="")
        self._csv = csv.writer(self._file)
        self._csv.writerow(TRUTH_COLUMNS)

    def write(self, frame: Frame) -> None:
        d = self.decimals
        for obj in self.renderer.truth(frame.index):
            x1, y1, x2, y2 = obj.box
            self._csv.writerow(
                [frame.recording, frame.index, f"{frame.timestamp_s:.6f}", obj.object_id, f"{obj.distance_m:.{d}f}", f"{obj.lateral_m:.{d}f}"]
                + [f"{c:.{d}f}" for c in (x1, y1, x2, y2, obj.foot[0], obj.foot[1])]
            )

    def close(self) -> None:
        self._file.close()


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


def output_names(name: str) -> dict[str, str]:
    """File (or folder) name of each format in the output folder."""
    return {"video": f"{name}.mp4", "mkv": f"{name}.mkv", "mcap": f"{name}_ros2", "bag": f"{name}.bag", "truth": "truth.csv", "marks": "marks.yaml"}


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
    if "marks" in paths:
        renderer.marks().save(paths["marks"])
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
