"""OpenLABEL files read with ``raillabel`` (Deutsche Bahn's devkit, the reader of OSDaR23).

What is used of a file, and how (OSDaR23's layout, as raillabel documents it):

* **Coordinate systems**: ``base`` is the train's frame: x forward along the track, y left,
  z up, the origin on the rail plane between the rails (OSDaR23). Each sensor's extrinsics
  (``pose_wrt_parent``: translation, quaternion x y z w) place it in ``base``. A camera's own
  axes are OSDaR23's x forward, y left, z up (a camera looking ahead has a quaternion near
  identity); a file whose camera axes are the optical ones (z forward) is recognised by which
  axis points ahead.
* **Streams**: a camera stream (``rgb_center``, ``ir_center``, ...) has a 3x4 ``camera_matrix``
  (fx, fy, cx, cy; pixel centres at integers, cx = 319.5 for 640 columns) and OpenCV's
  distortion (k1, k2, p1, p2, k3). Each frame's ``streams`` entry of that stream gives its
  timestamp and image file (``uri``).
* **Objects**: 2D boxes (``bbox``: centre x, y and width, height in pixels) of a stream, and 3D
  cuboids (centre, quaternion, size in metres) in a sensor's coordinate system (OSDaR23:
  ``lidar``, whose pose is ``base``'s). The object's ``type`` is its label (``person``).

A box's **distance** is the ground range from the camera (its position through the stream's
extrinsics) to the centre of the object's cuboid in the same frame, in base's x-y plane;
NaN when the object has no cuboid in that frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path, PurePosixPath

import numpy as np

from fuzzyh_batch.calibration.camera import DISTORTION_KEYS, angles_from_rotation
from fuzzyh_batch.labels.table import BoxTable, LabelsError, check_boxes, object_ids, seconds_to_ns

INSTALL_HINT = "pip install 'fuzzyh-batch[openlabel]' (or: pip install raillabel)"
BASE = "base"
# base (x forward, y left, z up) -> this project's world (X right, Y forward, Z up)
BASE_TO_WORLD = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def raillabel_module():
    try:
        import raillabel
    except ImportError:
        raise LabelsError(f"reading OpenLABEL needs the raillabel package: {INSTALL_HINT}") from None
    return raillabel


def is_openlabel(data) -> bool:
    return isinstance(data, dict) and isinstance(data.get("openlabel"), dict)


def load_scene(path: str | Path):
    """The raillabel Scene of an OpenLABEL file (re-read only when the file changes)."""
    path = Path(path)
    try:
        stat = path.stat()
    except OSError as exc:
        raise LabelsError(f"{path}: cannot read: {exc.strerror or exc}") from None
    return _load(str(path), stat.st_mtime_ns, stat.st_size)


@lru_cache(maxsize=4)
def _load(path: str, mtime_ns: int, size: int):
    raillabel = raillabel_module()
    try:
        return raillabel.load(path)
    except Exception as exc:  # JSON or schema errors of any kind: one line, the file named
        text = str(exc).strip().splitlines()
        raise LabelsError(f"{path}: not an OpenLABEL file raillabel can read: {text[0] if text else type(exc).__name__}") from None


def camera_streams(scene) -> list[str]:
    camera = raillabel_module().format.Camera
    return sorted(name for name, sensor in scene.sensors.items() if isinstance(sensor, camera))


def camera_stream(scene, stream: str | None, path) -> tuple[str, object]:
    """(name, raillabel Camera) of the named camera stream (or of the only one)."""
    cameras = camera_streams(scene)
    listing = ", ".join(cameras) or "none"
    if stream is None:
        if len(cameras) != 1:
            raise LabelsError(f"{path}: stream: the file has {len(cameras)} camera streams ({listing}); name one")
        stream = cameras[0]
    if stream not in scene.sensors:
        raise LabelsError(f"{path}: stream {stream!r}: no such stream; camera streams: {listing}")
    if stream not in cameras:
        kind = type(scene.sensors[stream]).__name__.lower()
        raise LabelsError(f"{path}: stream {stream!r} is a {kind}, not a camera; camera streams: {listing}")
    return stream, scene.sensors[stream]


def quaternion_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w), normalised first."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0:
        raise ValueError("a zero quaternion is no rotation")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def sensor_pose(scene, sensor_id: str, path) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) placing a coordinate system in base: p_base = R @ p + t (identity for base and
    for a sensor without extrinsics)."""
    sensor = scene.sensors.get(sensor_id)
    extrinsics = getattr(sensor, "extrinsics", None)
    if sensor_id == BASE or extrinsics is None:
        return np.eye(3), np.zeros(3)
    q, p = extrinsics.quat, extrinsics.pos
    try:
        rotation = quaternion_matrix(q.x, q.y, q.z, q.w)
    except ValueError as exc:
        raise LabelsError(f"{path}: coordinate_systems.{sensor_id}.pose_wrt_parent.quaternion: {exc}") from None
    return rotation, np.array([p.x, p.y, p.z], dtype=np.float64)


def optical_axes(rotation: np.ndarray) -> np.ndarray:
    """Rows: the camera's optical right, down and forward axes in base. OSDaR23's camera axes
    are x forward, y left, z up; optical ones (z forward) are taken as such."""
    x_axis, y_axis, z_axis = rotation[:, 0], rotation[:, 1], rotation[:, 2]
    if x_axis[0] >= z_axis[0]:
        return np.stack([-y_axis, -z_axis, x_axis])
    return np.stack([x_axis, y_axis, z_axis])


def stream_camera_keys(path, stream: str | None) -> dict:
    """Camera-file keys (intrinsics, distortion, mounting) of an OpenLABEL camera stream."""
    scene = load_scene(path)
    stream, camera = camera_stream(scene, stream, path)
    intr = camera.intrinsics
    key = f"streams.{stream}.stream_properties.intrinsics_pinhole"
    k = [float(v) for v in intr.camera_matrix]
    if len(k) != 12 or k[1] != 0.0 or k[4] != 0.0 or k[8:11] != [0.0, 0.0, 1.0]:
        raise LabelsError(f"{path}: {key}.camera_matrix: expected [fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0] (no skew)")
    distortion = [float(v) for v in intr.distortion]
    if len(distortion) != 5:
        raise LabelsError(f"{path}: {key}.distortion_coeffs: expected 5 numbers (k1, k2, p1, p2, k3)")
    out = {"image_size": [int(intr.width_px), int(intr.height_px)], "fx": k[0], "fy": k[5], "cx": k[2], "cy": k[6]}
    out.update(zip(DISTORTION_KEYS, distortion))
    if camera.extrinsics is None:
        return out  # no mounting in the file: it must be given apart
    rotation, position = sensor_pose(scene, stream, path)
    world = optical_axes(rotation) @ BASE_TO_WORLD.T  # each optical axis in this project's world
    pitch, yaw, roll = angles_from_rotation(world)
    out.update(height_m=float(position[2]), lateral_m=float(-position[1]), pitch_deg=pitch, yaw_deg=yaw, roll_deg=roll)
    return out


@dataclass
class StreamLabels:
    """The 2D boxes of one stream with what the file says of each (N rows)."""

    stream: str
    boxes: BoxTable  # frame = OpenLABEL frame id, timestamp_ns and name from the stream's frames
    object_name: np.ndarray  # (N,) str
    distance_m: np.ndarray  # (N,) ground range from the camera to the cuboid centre, NaN without cuboid
    lateral_m: np.ndarray  # (N,) right of base's x axis (the track centre line), NaN without cuboid


def stream_labels(path, stream: str | None, labels=None) -> StreamLabels:
    """Every 2D box of the camera stream (of objects whose type is in ``labels``; None = all),
    with the distance from its object's cuboid in the same frame."""
    path = Path(path)
    scene = load_scene(path)
    stream = camera_stream(scene, stream, path)[0]
    fmt = raillabel_module().format
    camera_at = sensor_pose(scene, stream, path)[1]
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    wanted = None if labels is None else set(labels)
    rows, frames, stamps, names, types, objects, distance, lateral = [], [], [], [], [], [], [], []
    for fid in sorted(scene.frames):
        frame = scene.frames[fid]
        ref = frame.sensors.get(stream)
        stamp = ref.timestamp if ref is not None and ref.timestamp is not None else frame.timestamp
        uri = getattr(ref, "uri", None)
        centres = {}
        for ann in frame.annotations.values():
            if isinstance(ann, fmt.Cuboid) and ann.object_id not in centres:
                if ann.sensor_id not in poses:
                    poses[ann.sensor_id] = sensor_pose(scene, ann.sensor_id, path)
                r, t = poses[ann.sensor_id]
                centres[ann.object_id] = r @ np.array([ann.pos.x, ann.pos.y, ann.pos.z]) + t
        for ann in frame.annotations.values():
            if not isinstance(ann, fmt.Bbox) or ann.sensor_id != stream:
                continue
            obj = scene.objects.get(ann.object_id)
            kind = obj.type if obj is not None else "object"
            if wanted is not None and kind not in wanted:
                continue
            cx, cy, w, h = float(ann.pos.x), float(ann.pos.y), float(ann.size.x), float(ann.size.y)
            rows.append((cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2))
            frames.append(int(fid))
            stamps.append(None if stamp is None else seconds_to_ns(stamp))
            names.append(PurePosixPath(uri).name if uri else None)
            types.append(kind)
            objects.append(obj.name if obj is not None else str(ann.object_id))
            centre = centres.get(ann.object_id)
            distance.append(np.nan if centre is None else float(math.hypot(*(centre[:2] - camera_at[:2]))))
            lateral.append(np.nan if centre is None else float(-centre[1]))
    n = len(rows)
    xyxy = np.array(rows, dtype=np.float64).reshape(n, 4)
    check_boxes(xyxy, str(path), [f"frame {f}, {o}, {stream} box" for f, o in zip(frames, objects)])
    table = BoxTable(
        path, xyxy, np.ones(n), np.array(types, dtype=object), object_ids(objects),
        np.array(frames, dtype=np.int64),
        np.array(stamps, dtype=np.int64) if n and all(s is not None for s in stamps) else None,
        np.array(names, dtype=object) if n and all(nm is not None for nm in names) else None,
    )  # fmt: skip
    return StreamLabels(stream, table, np.array(objects, dtype=object), np.array(distance), np.array(lateral))
