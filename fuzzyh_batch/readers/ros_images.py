"""ROS image messages to numpy images (mono HxW, or HxWx3 BGR as OpenCV uses).

``sensor_msgs/Image``: encodings mono8, 8UC1, mono16, 16UC1, rgb8, bgr8, rgba8, bgra8 (plus
8UC3/8UC4, taken as BGR/BGRA like cv_bridge does); ``step`` (bytes per row, rows may be
padded) and ``is_bigendian`` are honoured. ``sensor_msgs/CompressedImage``: jpeg and png
(8- and 16-bit), with the ``format`` string as image_transport writes it,
``"<encoding>; <jpeg|png> compressed <colour order>"`` (e.g. ``"16UC1; png compressed "``,
``"rgb8; jpeg compressed bgr8"``), or a bare ``"jpeg"``/``"png"``; ``compressedDepth`` png
(16UC1) too. A message that cannot become an image raises :class:`BadFrame` with a reason.
"""

from __future__ import annotations

import cv2
import numpy as np

IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
IMAGE_TYPES = (IMAGE_TYPE, COMPRESSED_TYPE)

# skip reasons (they end up in the manifest)
SKIP_SIZE_MISMATCH = "data_size_mismatch"  # len(data) != step * height, or step too small
SKIP_BAD_DIMENSIONS = "bad_dimensions"  # zero width or height
SKIP_UNSUPPORTED_ENCODING = "unsupported_encoding"
SKIP_UNDECODABLE = "undecodable"  # compressed data that does not decode
SKIP_UNDESERIALISABLE = "undeserialisable"  # message bytes that do not parse as the type

# encoding -> (numpy item type, channels, conversion to BGR or None)
_ENCODINGS: dict[str, tuple[str, int, int | None]] = {
    "mono8": ("u1", 1, None),
    "8uc1": ("u1", 1, None),
    "mono16": ("u2", 1, None),
    "16uc1": ("u2", 1, None),
    "bgr8": ("u1", 3, None),
    "8uc3": ("u1", 3, None),
    "rgb8": ("u1", 3, cv2.COLOR_RGB2BGR),
    "bgra8": ("u1", 4, cv2.COLOR_BGRA2BGR),
    "8uc4": ("u1", 4, cv2.COLOR_BGRA2BGR),
    "rgba8": ("u1", 4, cv2.COLOR_RGBA2BGR),
}

SUPPORTED_ENCODINGS = ("mono8", "8UC1", "mono16", "16UC1", "rgb8", "bgr8", "rgba8", "bgra8", "8UC3", "8UC4")


class BadFrame(Exception):
    """A message that cannot become an image; ``reason`` is the skip reason."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


def image_from_raw(height: int, width: int, encoding: str, is_bigendian: int, step: int, data) -> np.ndarray:
    """The image of a ``sensor_msgs/Image``; a view of ``data`` where no conversion is needed."""
    try:
        item, channels, to_bgr = _ENCODINGS[encoding.strip().lower()]
    except KeyError:
        raise BadFrame(SKIP_UNSUPPORTED_ENCODING, repr(encoding)) from None
    if height <= 0 or width <= 0:
        raise BadFrame(SKIP_BAD_DIMENSIONS, f"{width}x{height}")
    size = 2 if item == "u2" else 1
    row_bytes = width * channels * size
    data = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    if step < row_bytes or data.size != step * height:
        raise BadFrame(SKIP_SIZE_MISMATCH, f"{data.size} bytes for step {step} x height {height}, width {width} {encoding}")
    rows = data.reshape(height, step)
    if step != row_bytes:
        rows = rows[:, :row_bytes]
    dtype = np.dtype((">" if is_bigendian else "<") + item) if size > 1 else np.dtype(np.uint8)
    if rows.flags.c_contiguous:
        image = rows.view(dtype)
    else:
        image = np.ascontiguousarray(rows).view(dtype)
    if size > 1 and not dtype.isnative:
        image = image.byteswap().view(dtype.newbyteorder("="))
    image = image.reshape(height, width, channels) if channels > 1 else image.reshape(height, width)
    if to_bgr is not None:
        image = cv2.cvtColor(image, to_bgr)
    return image


def image_from_message(msg) -> np.ndarray:
    """The image of a deserialised ``sensor_msgs/Image`` message."""
    return image_from_raw(msg.height, msg.width, msg.encoding, msg.is_bigendian, msg.step, msg.data)


def parse_compressed_format(fmt: str) -> tuple[str, str, str]:
    """(source encoding, codec, colour order of the compressed data) from a CompressedImage
    ``format`` string; missing parts are ''. ``"rgb8; jpeg compressed bgr8"`` ->
    ``("rgb8", "jpeg", "bgr8")``; ``"png"`` -> ``("", "png", "")``."""
    text = fmt.strip()
    if ";" not in text:
        return "", text.lower(), ""
    encoding, _, rest = text.partition(";")
    words = rest.split()
    lower = [w.lower() for w in words]
    codec = next((w for w in lower if w in ("jpeg", "jpg", "png", "tiff", "rvl")), "")
    codec = "jpeg" if codec == "jpg" else codec
    if "compresseddepth" in lower:
        # compressed_depth_image_transport: png after a config header (rvl is not supported)
        codec = "rvl" if codec == "rvl" else "compressedDepth"
    order = ""
    if "compressed" in lower and lower.index("compressed") + 1 < len(lower):
        order = lower[lower.index("compressed") + 1]
    return encoding.strip(), codec, order


# compressed_depth_image_transport puts a 12-byte config header (format + 2 floats) before the png
_DEPTH_HEADER_BYTES = 12


def image_from_compressed(fmt: str, data) -> np.ndarray:
    """The image of a ``sensor_msgs/CompressedImage`` (its ``format`` and ``data``)."""
    encoding, codec, order = parse_compressed_format(fmt)
    buf = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    if codec == "compressedDepth":
        buf = buf[_DEPTH_HEADER_BYTES:]
    elif codec not in ("jpeg", "png", "tiff", ""):
        raise BadFrame(SKIP_UNDECODABLE, f"format {fmt!r}")
    image = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if buf.size else None
    if image is None:
        raise BadFrame(SKIP_UNDECODABLE, f"{buf.size} bytes of format {fmt!r}")
    if image.ndim == 3:
        if image.shape[2] == 4:
            image = cv2.cvtColor(image, cv2.COLOR_RGBA2BGR if order.startswith("rgb") else cv2.COLOR_BGRA2BGR)
        elif order.startswith("rgb"):
            # the producer encoded RGB-ordered data: the decoded array is RGB
            image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    return image


def compressed_image_from_message(msg) -> np.ndarray:
    return image_from_compressed(msg.format, msg.data)


def decode_message(msg, msgtype: str) -> np.ndarray:
    """The image of a deserialised Image or CompressedImage message."""
    if msgtype == COMPRESSED_TYPE:
        return compressed_image_from_message(msg)
    return image_from_message(msg)


def stamp_ns(msg) -> int:
    """The header stamp of a message in nanoseconds (0 when not set)."""
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
