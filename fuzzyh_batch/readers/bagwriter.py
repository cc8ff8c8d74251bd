"""Writing frames to an image topic of a ROS bag (ROS 1, ROS 2 sqlite3 or MCAP) with rosbags.

The inverse of the ``rosbag`` reader, for making test and benchmark bags (e.g. from synthetic
scenarios): ``sensor_msgs/Image`` in any of the reader's encodings, or ``CompressedImage``
(jpeg/png) with the ``format`` string image_transport writes. :class:`ImageBagWriter` writes
one image at a time (e.g. while rendering), :func:`write_image_bag` a whole sequence.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Literal

import cv2
import numpy as np
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

from fuzzyh_batch.readers.ros_images import COMPRESSED_TYPE, IMAGE_TYPE

Storage = Literal["ros1", "sqlite3", "mcap"]

# encoding -> (channels, numpy type, conversion from BGR (or mono) to the encoding's order)
_FROM_BGR = {
    "mono8": (1, np.uint8, None),
    "8UC1": (1, np.uint8, None),
    "mono16": (1, np.uint16, None),
    "16UC1": (1, np.uint16, None),
    "bgr8": (3, np.uint8, None),
    "rgb8": (3, np.uint8, cv2.COLOR_BGR2RGB),
    "bgra8": (4, np.uint8, cv2.COLOR_BGR2BGRA),
    "rgba8": (4, np.uint8, cv2.COLOR_BGR2RGBA),
}


def image_payload(image: np.ndarray, encoding: str, *, bigendian: bool = False, row_padding: int = 0) -> dict:
    """The Image message fields (height, width, encoding, is_bigendian, step, data) for a
    mono or BGR image; rows padded with ``row_padding`` bytes to test ``step`` handling."""
    channels, dtype, convert = _FROM_BGR[encoding]
    image = np.asarray(image, dtype=dtype)
    if convert is not None:
        image = cv2.cvtColor(image, convert)
    if bigendian and image.dtype.itemsize > 1:
        image = image.astype(image.dtype.newbyteorder(">"))
    height, width = image.shape[:2]
    rows = np.ascontiguousarray(image).view(np.uint8).reshape(height, -1)
    if row_padding:
        rows = np.concatenate([rows, np.full((height, row_padding), 0xAB, np.uint8)], axis=1)
    return {
        "height": height,
        "width": width,
        "encoding": encoding,
        "is_bigendian": int(bigendian),
        "step": rows.shape[1],
        "data": rows.reshape(-1),
    }


def compressed_payload(image: np.ndarray, encoding: str, codec: Literal["jpeg", "png"]) -> dict:
    """CompressedImage fields as image_transport's compressed publisher writes them: colour
    images are compressed from BGR and say so (``"rgb8; jpeg compressed bgr8"``), mono ones
    carry nothing after "compressed" (``"16UC1; png compressed "``)."""
    ok, buf = cv2.imencode(".jpg" if codec == "jpeg" else ".png", image)
    if not ok:
        raise ValueError(f"cannot {codec}-encode a {image.dtype} image of shape {image.shape}")
    colour = image.ndim == 3
    fmt = f"{encoding}; {codec} compressed " + ("bgr8" if colour else "")
    return {"format": fmt, "data": buf.reshape(-1)}


class ImageBagWriter:
    """Writes images one at a time to an image topic of a new bag (a .bag file for ros1, a
    folder otherwise); use as a context manager or call :meth:`close`.

    ROS 1 bags may have their chunks compressed (bz2, lz4) and a chunk size other than
    rosbags' 1 MiB; ROS 2 bags may be zstd-compressed per file or per message."""

    def __init__(
        self,
        path: Path | str,
        *,
        storage: Storage = "mcap",
        topic: str = "/camera/image",
        encoding: str = "mono16",
        compressed: Literal["jpeg", "png"] | None = None,
        frame_id: str = "camera",
        bigendian: bool = False,
        row_padding: int = 0,
        ros1_compression: Literal["none", "bz2", "lz4"] = "none",
        ros1_chunk_bytes: int | None = None,
        ros2_compression: Literal["none", "file", "message"] = "none",
    ):
        self.path = Path(path)
        self.ros1 = storage == "ros1"
        self.typestore = get_typestore(Stores.ROS1_NOETIC if self.ros1 else Stores.ROS2_HUMBLE)
        self.msgtype = COMPRESSED_TYPE if compressed else IMAGE_TYPE
        self.encoding, self.compressed, self.frame_id = encoding, compressed, frame_id
        self.bigendian, self.row_padding = bigendian, row_padding
        if self.ros1:
            writer = Ros1Writer(self.path)
            if ros1_compression != "none":
                writer.set_compression(Ros1Writer.CompressionFormat[ros1_compression.upper()])
            if ros1_chunk_bytes is not None:
                writer.chunk_threshold = ros1_chunk_bytes
            self._serialize = self.typestore.serialize_ros1
        else:
            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            writer = Ros2Writer(self.path, version=9, storage_plugin=plugin)
            if ros2_compression != "none":
                writer.set_compression(CompressionMode[ros2_compression.upper()], CompressionFormat.ZSTD)
            self._serialize = self.typestore.serialize_cdr
        writer.open()
        self._writer = writer
        self._conn = writer.add_connection(topic, self.msgtype, typestore=self.typestore)
        self._seq = 0

    def write(self, image: np.ndarray, log_ns: int, stamp_ns: int | None = None) -> None:
        """One message: ``image`` (mono or BGR) logged at ``log_ns``, header stamp
        ``stamp_ns`` (default: the log time)."""
        types = self.typestore.types
        stamp = log_ns if stamp_ns is None else stamp_ns
        header_fields = {
            "stamp": types["builtin_interfaces/msg/Time"](sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000),
            "frame_id": self.frame_id,
        }
        if self.ros1:
            header_fields["seq"] = self._seq
        if self.compressed:
            fields = compressed_payload(image, self.encoding, self.compressed)
        else:
            fields = image_payload(image, self.encoding, bigendian=self.bigendian, row_padding=self.row_padding)
        msg = types[self.msgtype](header=types["std_msgs/msg/Header"](**header_fields), **fields)
        self._writer.write(self._conn, log_ns, self._serialize(msg, self.msgtype))
        self._seq += 1

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> "ImageBagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_image_bag(
    path: Path | str,
    images: Iterable[np.ndarray],
    *,
    start_ns: int = 1_700_000_000_000_000_000,
    period_ns: int = 16_666_667,
    stamp_offset_ns: int = 0,
    **options,
) -> Path:
    """Write ``images`` (mono or BGR arrays) as one message each; log time of message i is
    ``start_ns + i * period_ns``, its header stamp that plus ``stamp_offset_ns``. ``options``
    are those of :class:`ImageBagWriter`. Returns the bag path."""
    with ImageBagWriter(path, **options) as writer:
        for i, image in enumerate(images):
            t = start_ns + i * period_ns
            writer.write(image, t, t + stamp_offset_ns)
    return writer.path
