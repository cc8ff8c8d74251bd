"""Writing OpenLABEL files with raillabel for tests, laid out as OSDaR23 lays them out: a
``base`` frame (x forward, y left, z up, origin on the rail plane), camera streams whose
extrinsics use OSDaR23's camera axes (x forward, y left, z up), cuboids in the ``lidar``
coordinate system (the pose of base), each object's 2D box in each camera the projection of
its cuboid. The projection here is the tests' own pinhole (no code of the package), so that a
test checks the package's conventions against an independent one."""

from __future__ import annotations

import math
import uuid
from dataclasses import dataclass, field
from decimal import Decimal
from pathlib import Path

import numpy as np
import raillabel
from raillabel.format import (
    Bbox,
    Camera,
    Cuboid,
    Frame,
    IntrinsicsPinhole,
    Lidar,
    Metadata,
    Object,
    Point2d,
    Point3d,
    Quaternion,
    Scene,
    SensorReference,
    Size2d,
    Size3d,
    Transform,
)


def rotation_base(pitch_deg: float, yaw_deg: float = 0.0, roll_deg: float = 0.0) -> np.ndarray:
    """Columns: the camera's x (forward), y (left), z (up) in base. Pitch + = looking down (a
    turn about y, the left axis), yaw + = looking right (about z by -yaw), roll + = clockwise as
    seen from behind (about x)."""
    p, y, r = (math.radians(a) for a in (pitch_deg, yaw_deg, roll_deg))
    rz = np.array([[math.cos(-y), -math.sin(-y), 0], [math.sin(-y), math.cos(-y), 0], [0, 0, 1]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    return rz @ ry @ rx


def quaternion(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix (w > 0 branch: rotations under 180 degrees)."""
    m = rotation
    w = math.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    return ((m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), (m[1, 0] - m[0, 1]) / (4 * w), w)


@dataclass
class CameraStream:
    name: str
    size: tuple[int, int]
    fx: float
    position: tuple[float, float, float]  # in base, metres
    rotation: np.ndarray  # columns: camera x (forward), y (left), z (up) in base
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def K(self) -> np.ndarray:
        w, h = self.size
        cx = (w - 1) / 2 if self.cx is None else self.cx
        cy = (h - 1) / 2 if self.cy is None else self.cy
        return np.array([[self.fx, 0, cx], [0, self.fy or self.fx, cy], [0, 0, 1.0]])

    def project(self, points_base) -> np.ndarray:
        """Ideal pinhole image points of base points (N, 3)."""
        p = (np.asarray(points_base, dtype=np.float64) - np.asarray(self.position)) @ self.rotation  # R^T (p - t)
        optical = np.stack([-p[:, 1], -p[:, 2], p[:, 0]], axis=1)
        q = optical @ self.K.T
        return q[:, :2] / q[:, 2:3]

    def sensor(self) -> Camera:
        k = self.K
        w, h = self.size
        x, y, z, qw = quaternion(self.rotation)
        return Camera(
            intrinsics=IntrinsicsPinhole(
                camera_matrix=(k[0, 0], 0.0, k[0, 2], 0.0, 0.0, k[1, 1], k[1, 2], 0.0, 0.0, 0.0, 1.0, 0.0),
                distortion=tuple(self.distortion), width_px=w, height_px=h,
            ),
            extrinsics=Transform(pos=Point3d(*self.position), quat=Quaternion(x, y, z, qw)),
            uri=self.name,
        )  # fmt: skip


@dataclass
class Thing:
    """One labelled object in one frame: a cuboid (centre in base, size, metres)."""

    name: str
    type: str
    centre: tuple[float, float, float]
    size: tuple[float, float, float] = (0.5, 0.5, 1.75)
    boxed_in: tuple[str, ...] | None = None  # streams with a 2D box (default: every camera)
    cuboid: bool = True


@dataclass
class LabelledFrame:
    id: int
    timestamp: str  # seconds, decimal text (OSDaR23: Unix time with nine decimals)
    things: list[Thing] = field(default_factory=list)


def corners(centre, size) -> np.ndarray:
    offsets = np.array(np.meshgrid([-0.5, 0.5], [-0.5, 0.5], [-0.5, 0.5])).reshape(3, -1).T
    return np.asarray(centre) + offsets * np.asarray(size)


def image_name(stream: str, frame: LabelledFrame) -> str:
    """OSDaR23's image file name of a frame: frame id and the stream's timestamp."""
    return f"{frame.id:03d}_{frame.timestamp}.png"


def write_openlabel(path: Path, cameras: list[CameraStream], frames: list[LabelledFrame], name: str = "test sequence") -> Path:
    sensors = {c.name: c.sensor() for c in cameras}
    sensors["lidar"] = Lidar(extrinsics=Transform(pos=Point3d(0, 0, 0), quat=Quaternion(0, 0, 0, 1)), uri="lidar")
    objects: dict[uuid.UUID, Object] = {}
    ids: dict[str, uuid.UUID] = {}
    out_frames = {}
    for f in frames:
        stamp = Decimal(f.timestamp)
        refs = {c.name: SensorReference(stamp, f"/{c.name}/{image_name(c.name, f)}") for c in cameras}
        refs["lidar"] = SensorReference(stamp, f"/lidar/{f.id:03d}_{f.timestamp}.pcd")
        annotations = {}
        for t in f.things:
            if t.name not in ids:
                ids[t.name] = uuid.uuid5(uuid.NAMESPACE_OID, t.name)
                objects[ids[t.name]] = Object(name=t.name, type=t.type)
            oid = ids[t.name]
            if t.cuboid:
                annotations[uuid.uuid4()] = Cuboid(
                    pos=Point3d(*t.centre), quat=Quaternion(0, 0, 0, 1), size=Size3d(*t.size),
                    object_id=oid, sensor_id="lidar", attributes={},
                )  # fmt: skip
            for cam in cameras:
                if t.boxed_in is not None and cam.name not in t.boxed_in:
                    continue
                uv = cam.project(corners(t.centre, t.size))
                (x1, y1), (x2, y2) = uv.min(axis=0), uv.max(axis=0)
                annotations[uuid.uuid4()] = Bbox(
                    pos=Point2d((x1 + x2) / 2, (y1 + y2) / 2), size=Size2d(x2 - x1, y2 - y1),
                    object_id=oid, sensor_id=cam.name, attributes={},
                )  # fmt: skip
        out_frames[f.id] = Frame(timestamp=stamp, sensors=refs, annotations=annotations)
    scene = Scene(metadata=Metadata(schema_version="1.0.0", name=name), sensors=sensors, objects=objects, frames=out_frames)
    raillabel.save(scene, path)
    return path
