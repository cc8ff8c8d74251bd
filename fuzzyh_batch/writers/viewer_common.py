"""What the two viewer writers (``mcap`` for Foxglove, ``rosbag2`` for ROS 2) share: the
parameters of the stored frames and labels, the calibration file, the per-object records."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Literal

import yaml
from pydantic import Field

from fuzzyh_batch import yamlfile
from fuzzyh_batch.errors import StageError
from fuzzyh_batch.params import InputPath, StageParams
from fuzzyh_batch.writers.images import ImageSource


class ViewerParams(StageParams):
    image_format: Literal["raw", "jpeg", "png"] = Field(
        "jpeg",
        description="how frames are stored: jpeg (CompressedImage, small, lossy, 8-bit), raw (RawImage / "
        "sensor_msgs Image: mono8, mono16, bgr8; lossless, about 8x larger) or png (lossless, 8 or 16 bit, "
        "about 6 ms a 640x480 frame)",
    )
    image_source: ImageSource = Field(
        "image",
        description="which pixels to store: image (the 8-bit frame the detectors saw) or raw (the recording's "
        "own counts, e.g. 16-bit, when the reader normalised the frame)",
    )
    jpeg_quality: int = Field(90, ge=1, le=100, description="JPEG quality, 1-100 (image_format jpeg)")
    png_compression: int = Field(1, ge=0, le=9, description="PNG compression level, 0-9 (image_format png)")
    estimators_in_labels: list[str] | None = Field(
        None, description="estimators whose distances the box labels show, in this order (null = all)"
    )
    calibration: InputPath | None = Field(
        None, description="calibration file (YAML) to store with the frames, for whoever opens the file later"
    )


def load_calibration(stage: str, path: Path) -> tuple[bytes, dict]:
    """The calibration file's bytes and its YAML content (a mapping)."""
    try:
        raw = Path(path).read_bytes()
        content = yamlfile.safe_load(raw)
    except (OSError, yaml.YAMLError) as exc:
        raise StageError(f"{stage}: cannot read calibration file {path} (key 'calibration'): {exc}") from None
    if not isinstance(content, dict):
        raise StageError(f"{stage}: calibration file {path} (key 'calibration') is not a YAML mapping")
    return raw, content


def jsonable(value):
    """YAML content as strict JSON (NaN/inf become null; dates and other scalars become text)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, (bool, int, str)):
        return value
    return str(value)


def field_names(estimators: list[str]) -> dict[str, str]:
    """Estimator name -> a field name made of letters, digits and ``_`` only, as Foxglove's
    message paths (Plot panel) and ROS field names accept (``H400-950`` -> ``H400_950``)."""
    out: dict[str, str] = {}
    for name in estimators:
        key = re.sub(r"\W", "_", name, flags=re.ASCII) or "_"
        base, k = key, 2
        while key in out.values():
            key, k = f"{base}_{k}", k + 1
        out[name] = key
    return out
