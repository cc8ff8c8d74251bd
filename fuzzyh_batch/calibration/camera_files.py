"""Reading a camera model from the files users have: this project's camera file, a ROS
``sensor_msgs/CameraInfo`` YAML (which has no mounting: it is given apart), a mounting file.

Every problem is a one-line :class:`CalibrationError` naming the file and the key.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fuzzyh_batch.calibration.camera import DISTORTION_KEYS, MOUNTING_KEYS, CameraModel
from fuzzyh_batch.calibration.marks import read_yaml_mapping, validate_mapping
from fuzzyh_batch.errors import CalibrationError

CAMERA_KEYS_TEXT = "image_size, fx, fy, cx, cy, k1 k2 p1 p2 k3 and the mounting (height_m, pitch_deg, roll_deg, yaw_deg, lateral_m)"
MOUNTING_HINT = "give the mounting: --height-m (and --pitch-deg, --roll-deg, --yaw-deg, --lateral-m) or --mounting FILE"
# ROS distortion models whose coefficients are OpenCV's (k1, k2, p1, p2, k3[, k4, k5, k6])
ROS_PINHOLE_MODELS = ("plumb_bob", "rational_polynomial", "")


def is_camera_info(data: dict) -> bool:
    """Whether a YAML mapping is a ROS CameraInfo: the camera_calibration file
    (``camera_matrix``) or a message dump (``K`` in ROS 1, ``k`` in ROS 2)."""
    return "camera_matrix" in data or (("K" in data or "k" in data) and ("width" in data or "image_width" in data))


def load_camera(path: str | Path, mounting: dict | None = None) -> CameraModel:
    """The camera model of a camera file or a CameraInfo YAML, with the ``mounting`` keys given
    (from options or a mounting file) laid over what the file says."""
    path = Path(path)
    data = read_yaml_mapping(path, "camera", CAMERA_KEYS_TEXT)
    mounting = {k: v for k, v in (mounting or {}).items() if v is not None}
    if is_camera_info(data):
        data = camera_info_intrinsics(data, path)
        if "height_m" not in mounting:
            raise CalibrationError(f"{path}: height_m: a CameraInfo file has no mounting; {MOUNTING_HINT}")
    return validate_mapping({**data, **mounting}, CameraModel, path)


def load_mounting(path: str | Path) -> dict:
    """The mounting keys of a mounting file (or of a camera file: its other keys are ignored)."""
    data = read_yaml_mapping(path, "mounting", ", ".join(MOUNTING_KEYS))
    found = {k: data[k] for k in MOUNTING_KEYS if k in data}
    if not found:
        raise CalibrationError(f"{path}: no mounting keys; expected {', '.join(MOUNTING_KEYS)}")
    return found


def _matrix(data: dict, keys: tuple[str, ...], size: int, path: Path) -> tuple[str, list[float]] | None:
    """(key, values) of the first key present: a flat list or a {rows, cols, data} mapping."""
    for key in keys:
        if key not in data:
            continue
        value = data[key]
        if isinstance(value, dict):
            value = value.get("data")
        try:
            values = [float(x) for x in value]
        except (TypeError, ValueError):
            raise CalibrationError(f"{path}: {key}: expected a list of numbers") from None
        if size and len(values) != size:
            raise CalibrationError(f"{path}: {key}: expected {size} numbers, found {len(values)}")
        if not all(np.isfinite(values)):
            raise CalibrationError(f"{path}: {key}: the numbers must be finite")
        return key, values
    return None


def camera_info_intrinsics(data: dict, path: Path) -> dict:
    """image_size, fx, fy, cx, cy and distortion of a CameraInfo YAML, as camera-file keys."""
    width = data.get("image_width", data.get("width"))
    height = data.get("image_height", data.get("height"))
    if width is None or height is None:
        raise CalibrationError(f"{path}: image_width/image_height: the CameraInfo has no image size")
    for key in ("binning_x", "binning_y"):
        if int(data.get(key) or 0) > 1:
            raise CalibrationError(f"{path}: {key}: binned camera info is not supported; give the unbinned one")
    found = _matrix(data, ("camera_matrix", "K", "k"), 9, path)
    if found is None:
        raise CalibrationError(f"{path}: camera_matrix: the CameraInfo has no camera matrix (K)")
    key, k = found
    if k[1] != 0.0 or k[3] != 0.0 or k[6:] != [0.0, 0.0, 1.0]:
        raise CalibrationError(f"{path}: {key}: expected [fx, 0, cx, 0, fy, cy, 0, 0, 1] (no skew)")
    model = str(data.get("distortion_model") or "")
    if model not in ROS_PINHOLE_MODELS:
        raise CalibrationError(
            f"{path}: distortion_model: {model!r} is not supported; use plumb_bob or rational_polynomial (OpenCV's pinhole models)"
        )
    found = _matrix(data, ("distortion_coefficients", "D", "d"), 0, path)
    coeffs = found[1] if found else []
    if len(coeffs) > 5 and any(c != 0.0 for c in coeffs[5:]):
        raise CalibrationError(f"{path}: distortion_coefficients: k4, k5, k6 of the rational model are not supported (must be 0)")
    coeffs = (coeffs + [0.0] * 5)[:5]
    return {"image_size": [width, height], "fx": k[0], "fy": k[4], "cx": k[2], "cy": k[5], **dict(zip(DISTORTION_KEYS, coeffs))}
