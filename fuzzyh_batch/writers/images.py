"""Choosing and encoding the pixels a writer stores for a frame."""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np

from fuzzyh_batch.types import Frame

ImageSource = Literal["image", "raw"]


def frame_pixels(frame: Frame, source: ImageSource) -> np.ndarray:
    """The frame's pixels to store: ``image`` (what the detectors saw, usually 8-bit) or
    ``raw`` (the recording's own counts, e.g. 16-bit, when a reader normalised the frame;
    falls back to ``image`` when there is no separate raw frame)."""
    if source == "raw" and frame.raw is not None:
        return frame.raw
    return frame.image


def stretch_to_8bit(image: np.ndarray) -> np.ndarray:
    """An 8-bit version of any mono or colour image: uint8 is returned as is, other types are
    stretched linearly between their 0.5 and 99.5 percentiles (estimated on every 8th pixel
    of every 8th row, which is cheap and stable), as thermal viewers do."""
    if image.dtype == np.uint8:
        return image
    sample = image[::8, ::8].astype(np.float32)
    lo, hi = np.percentile(sample, (0.5, 99.5))
    scale = 255.0 / max(float(hi - lo), 1e-6)
    return cv2.convertScaleAbs(image, alpha=scale, beta=-float(lo) * scale)


def raw_encoding(image: np.ndarray) -> str | None:
    """The Foxglove/ROS ``RawImage`` encoding name of an array, or None if it has none."""
    if image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 1):
        return {np.dtype(np.uint8): "mono8", np.dtype(np.uint16): "mono16"}.get(image.dtype)
    if image.ndim == 3 and image.dtype == np.uint8:
        return {3: "bgr8", 4: "bgra8"}.get(image.shape[2])
    return None


def encode_compressed(image: np.ndarray, fmt: Literal["png", "jpeg"], jpeg_quality: int, png_compression: int) -> bytes:
    """PNG (8 or 16 bit, lossless) or JPEG (8 bit; 16-bit frames are stretched to 8 bit)."""
    if fmt == "png":
        ok, buf = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, png_compression])
    else:
        ok, buf = cv2.imencode(".jpg", stretch_to_8bit(image), [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
    if not ok:  # pragma: no cover - OpenCV refuses only unsupported arrays, checked by callers
        raise ValueError(f"OpenCV could not encode a {image.dtype} {image.shape} image as {fmt}")
    return buf.tobytes()
