"""The ``rosbag2`` writer: the mcap writer's content as a ROS 2 bag (MCAP storage), for ROS users.

One ``<recording id>_ros2.mcap`` per recording: a rosbag2 storage file (profile ``ros2``, CDR
messages, the bag's metadata in its ``rosbag2`` metadata record), written with rosbags (no ROS
installation needed), for ``ros2 bag play`` (or ``ros2 bag reindex`` on a folder holding it) and
Foxglove:

- ``/camera/image/compressed``: ``sensor_msgs/msg/CompressedImage`` (jpeg, png; ``format`` as
  image_transport writes it), or ``/camera/image``: ``sensor_msgs/msg/Image`` for raw frames;
- ``/camera/annotations``: ``foxglove_msgs/msg/ImageAnnotations`` (boxes, rails, labels; the
  message definition travels in the bag, so Foxglove needs nothing installed);
- ``/distances``: ``fuzzyh_batch_msgs/msg/ObjectDistances``, one per frame, an entry per object
  with one ``float64`` field per estimator under ``distance_m`` (NaN where none) and the reason
  under ``reason``;
- ``/calibration``: ``std_msgs/msg/String`` with the calibration YAML, once at the first frame;
  also in the bag metadata under ``custom_data: calibration``.

Every message's log time and header stamp is the frame's own ``timestamp_ns``.
"""

from __future__ import annotations

import math
import os
import re
import shutil
from typing import Literal

import numpy as np
from pydantic import Field
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from fuzzyh_batch.errors import StageError
from fuzzyh_batch.readers.bagwriter import image_payload
from fuzzyh_batch.readers.ros_images import COMPRESSED_TYPE, IMAGE_TYPE
from fuzzyh_batch.stages import OutputFiles
from fuzzyh_batch.types import FrameResult, RecordingInfo
from fuzzyh_batch.writers import annotate
from fuzzyh_batch.writers.images import encode_compressed, frame_pixels, raw_encoding
from fuzzyh_batch.writers.viewer_common import ViewerParams, field_names, load_calibration

STAGE = "writer 'rosbag2'"
FRAME_ID = "camera"
ANNOTATIONS_TYPE = "foxglove_msgs/msg/ImageAnnotations"
DISTANCES_TYPE = "fuzzyh_batch_msgs/msg/ObjectDistances"
STRING_TYPE = "std_msgs/msg/String"
ON_TRACK, OFF_TRACK, TRACK_UNKNOWN = 1, 0, -1

# foxglove_msgs as released for ROS 2 Humble (the fields Foxglove's Image panel reads)
FOXGLOVE_MSGS = {
    "foxglove_msgs/msg/Point2": "float64 x\nfloat64 y\n",
    "foxglove_msgs/msg/Color": "float64 r\nfloat64 g\nfloat64 b\nfloat64 a\n",
    "foxglove_msgs/msg/CircleAnnotation": (
        "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nfloat64 diameter\nfloat64 thickness\n"
        "foxglove_msgs/Color fill_color\nfoxglove_msgs/Color outline_color\n"
    ),
    "foxglove_msgs/msg/PointsAnnotation": (
        "builtin_interfaces/Time timestamp\nuint8 UNKNOWN=0\nuint8 POINTS=1\nuint8 LINE_LOOP=2\nuint8 LINE_STRIP=3\n"
        "uint8 LINE_LIST=4\nuint8 type\nfoxglove_msgs/Point2[] points\nfoxglove_msgs/Color outline_color\n"
        "foxglove_msgs/Color[] outline_colors\nfoxglove_msgs/Color fill_color\nfloat64 thickness\n"
    ),
    "foxglove_msgs/msg/TextAnnotation": (
        "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nstring text\nfloat64 font_size\n"
        "foxglove_msgs/Color text_color\nfoxglove_msgs/Color background_color\n"
    ),
    ANNOTATIONS_TYPE: (
        "foxglove_msgs/CircleAnnotation[] circles\nfoxglove_msgs/PointsAnnotation[] points\n"
        "foxglove_msgs/TextAnnotation[] texts\n"
    ),
}


def ros_field_names(estimators: list[str]) -> dict[str, str]:
    """Estimator name -> ROS field name (lower case, starts with a letter: ``H400-950`` ->
    ``h400_950``, ``2d`` -> ``e_2d``)."""
    lowered = [re.sub(r"^(?=[^a-z])", "e_", n.lower()) for n in estimators]
    keys = field_names(lowered)
    return {name: keys[low] for name, low in zip(estimators, lowered)}


def distance_msgs(keys: list[str]) -> dict[str, str]:
    """Definitions of the /distances messages for these estimator field names."""
    return {
        "fuzzyh_batch_msgs/msg/Distances": "".join(f"float64 {k}\n" for k in keys) or "bool none\n",
        "fuzzyh_batch_msgs/msg/Reasons": "".join(f"string {k}\n" for k in keys) or "bool none\n",
        "fuzzyh_batch_msgs/msg/ObjectDistance": (
            "int8 ON_TRACK=1\nint8 OFF_TRACK=0\nint8 TRACK_UNKNOWN=-1\n"
            "int64 NO_TRACK=-1\n"
            "int64 object\nint64 track\nstring label\nfloat64 score\nint8 on_track\nfloat64 foot_u\nfloat64 foot_v\n"
            "fuzzyh_batch_msgs/Distances distance_m\nfuzzyh_batch_msgs/Reasons reason\n"
        ),
        DISTANCES_TYPE: "std_msgs/Header header\nfuzzyh_batch_msgs/ObjectDistance[] objects\n",
    }


class Rosbag2Params(ViewerParams):
    compression: Literal["none", "zstd"] = Field(
        "none", description="compression of the MCAP chunks (zstd: smaller, readable by every MCAP reader)"
    )


class Rosbag2Writer:
    """Writes one ``<recording id>_ros2.mcap`` per recording (see the module docstring)."""

    def __init__(self, params: Rosbag2Params):
        self.params = params
        self._bag: Writer | None = None
        self._first = True
        self._calibration: tuple[bytes, dict] | None = None

    def open(self, recording: RecordingInfo, outputs: OutputFiles) -> None:
        p = self.params
        estimators = list(recording.estimator_names)
        annotate.check_label_estimators(STAGE, p.estimators_in_labels, estimators)
        if p.calibration is not None:
            self._calibration = load_calibration(STAGE, p.calibration)
        self._estimators = estimators
        self._tracked = recording.tracker is not None
        self._keys = ros_field_names(estimators)
        store = get_typestore(Stores.ROS2_HUMBLE)
        for name, text in {**FOXGLOVE_MSGS, **distance_msgs([self._keys[e] for e in estimators])}.items():
            store.register(get_types_from_msg(text, name))
        self._store, self._types = store, store.types
        # rosbags writes a bag folder; the output is its one storage file, which holds the bag's
        # metadata too (an MCAP metadata record "rosbag2"), so the folder is a scratch place
        # (named so that rosbags names the storage file, and the metadata its path, as the output)
        self._file = outputs.path(f"{recording.id}_ros2.mcap")
        self._scratch = self._file.with_name(self._file.name + ".bag")
        if self._scratch.exists():  # left by an earlier, failed run of this recording: ours to replace
            shutil.rmtree(self._scratch)
        path = self._scratch / f"{recording.id}_ros2"
        self._scratch.mkdir(parents=True)
        bag = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        if p.compression == "zstd":  # chunk compression inside the MCAP (rosbag2's "storage" mode)
            bag.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        bag.set_custom_data("recording", recording.id)
        bag.set_custom_data("pipeline", recording.pipeline_name)
        bag.set_custom_data("estimators", ",".join(estimators))
        bag.set_custom_data("distance_fields", ",".join(self._keys[e] for e in estimators))
        if self._calibration is not None:
            bag.set_custom_data("calibration", self._calibration[0].decode("utf-8", errors="replace"))
        bag.open()
        self._bag = bag
        raw = p.image_format == "raw"
        self._image_type = IMAGE_TYPE if raw else COMPRESSED_TYPE
        self._image = bag.add_connection("/camera/image" if raw else "/camera/image/compressed", self._image_type, typestore=store)
        self._annotations = bag.add_connection("/camera/annotations", ANNOTATIONS_TYPE, typestore=store)
        self._distances = bag.add_connection("/distances", DISTANCES_TYPE, typestore=store)
        self._calibration_conn = (
            bag.add_connection("/calibration", STRING_TYPE, typestore=store) if self._calibration is not None else None
        )

    def write(self, result: FrameResult) -> None:
        t = result.frame.timestamp_ns
        stamp = self._types["builtin_interfaces/msg/Time"](sec=t // 1_000_000_000, nanosec=t % 1_000_000_000)
        header = self._types["std_msgs/msg/Header"](stamp=stamp, frame_id=FRAME_ID)
        serialize, bag = self._store.serialize_cdr, self._bag
        if self._first:
            self._first = False
            if self._calibration_conn is not None:
                text = self._calibration[0].decode("utf-8", errors="replace")
                bag.write(self._calibration_conn, t, serialize(self._types[STRING_TYPE](data=text), STRING_TYPE))
        bag.write(self._image, t, serialize(self._image_message(result, header), self._image_type))
        bag.write(self._annotations, t, serialize(self._annotation_message(result, stamp), ANNOTATIONS_TYPE))
        bag.write(self._distances, t, serialize(self._distance_message(result, header), DISTANCES_TYPE))

    def close(self) -> None:
        if self._bag is not None:
            self._bag.close()
            self._bag = None
            (storage,) = self._scratch.glob("*/*.mcap")
            os.replace(storage, self._file)
            shutil.rmtree(self._scratch)

    def abort(self) -> None:
        """The recording failed: finish the file up to the failure, for inspection."""
        try:
            self.close()
        except Exception:  # the recording failed anyway; keep what is on disk
            self._bag = None

    # -- messages ----------------------------------------------------------------------------
    def _image_message(self, result: FrameResult, header):
        p = self.params
        pixels = frame_pixels(result.frame, p.image_source)
        encoding = raw_encoding(pixels)
        where = f"(recording {result.frame.recording!r}, frame {result.frame.index})"
        if encoding not in ("mono8", "mono16", "bgr8") and p.image_format != "jpeg":
            raise StageError(f"{STAGE}: image_format {p.image_format!r} cannot store a {pixels.dtype} image of shape {pixels.shape} {where}")
        if p.image_format == "raw":
            return self._types[IMAGE_TYPE](header=header, **image_payload(pixels, encoding))
        data = encode_compressed(pixels, p.image_format, p.jpeg_quality, p.png_compression)
        colour = pixels.ndim == 3 and pixels.shape[2] >= 3
        stored = ("bgr8" if colour else "mono8") if p.image_format == "jpeg" else encoding
        # image_transport's wording: "<encoding>; <codec> compressed <order of colour data>"
        fmt = f"{stored}; {p.image_format} compressed " + ("bgr8" if colour else "")
        return self._types[COMPRESSED_TYPE](header=header, format=fmt, data=np.frombuffer(data, np.uint8))

    def _annotation_message(self, result: FrameResult, stamp):
        T = self._types
        Point2, Color = T["foxglove_msgs/msg/Point2"], T["foxglove_msgs/msg/Color"]

        def colour(rgb, alpha=1.0):
            return Color(r=rgb[0], g=rgb[1], b=rgb[2], a=alpha)

        overlay = annotate.overlay_for(result, self.params.estimators_in_labels, self._tracked)
        points, texts = annotate.annotation_items(overlay, (result.frame.width, result.frame.height))
        background = colour(annotate.COLOUR_TEXT_BACKGROUND, annotate.TEXT_BACKGROUND_ALPHA)
        clear = colour((0.0, 0.0, 0.0), 0.0)
        return T[ANNOTATIONS_TYPE](
            circles=[],
            points=[
                T["foxglove_msgs/msg/PointsAnnotation"](
                    timestamp=stamp, type=p.type, points=[Point2(x=float(x), y=float(y)) for x, y in p.points],
                    outline_color=colour(p.colour), outline_colors=[], fill_color=clear, thickness=p.thickness,
                )
                for p in points
            ],
            texts=[
                T["foxglove_msgs/msg/TextAnnotation"](
                    timestamp=stamp, position=Point2(x=t.position[0], y=t.position[1]), text=t.text,
                    font_size=t.font_size, text_color=colour(t.colour), background_color=background,
                )
                for t in texts
            ],
        )  # fmt: skip

    def _distance_message(self, result: FrameResult, header):
        T = self._types
        dets = result.detections
        ids = annotate.object_ids(result, self._tracked)
        tracks = dets.track_id.tolist()
        feet = dets.foot_points
        keys = [self._keys[e] for e in self._estimators]
        objects = []
        for i in range(len(dets)):
            metres, reasons = {}, {}
            for name, key in zip(self._estimators, keys):
                est = result.estimates.get(name)
                metres[key] = float(est.metres[i]) if est is not None else math.nan
                reasons[key] = "" if est is None or est.reasons[i] is None else str(est.reasons[i])
            if not keys:
                metres, reasons = {"none": True}, {"none": True}
            on_track = TRACK_UNKNOWN if result.on_track is None else (ON_TRACK if result.on_track[i] else OFF_TRACK)
            objects.append(
                T["fuzzyh_batch_msgs/msg/ObjectDistance"](
                    object=ids[i], track=max(int(tracks[i]), -1), label=str(dets.label[i]), score=float(dets.score[i]), on_track=on_track,
                    foot_u=float(feet[i, 0]), foot_v=float(feet[i, 1]),
                    distance_m=T["fuzzyh_batch_msgs/msg/Distances"](**metres),
                    reason=T["fuzzyh_batch_msgs/msg/Reasons"](**reasons),
                )
            )  # fmt: skip
        return T[DISTANCES_TYPE](header=header, objects=objects)

