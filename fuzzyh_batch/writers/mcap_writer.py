"""The ``mcap`` writer: one MCAP file per recording that Foxglove opens as it is.

Channels (Foxglove's well-known schemas in protobuf, plus JSON with a JSON Schema for our own
records, both of which Foxglove decodes with no extension):

- ``/camera/image``: ``foxglove.RawImage`` (mono8, mono16, bgr8) or ``foxglove.CompressedImage``
  (png, jpeg), one per frame;
- ``/camera/annotations``: ``foxglove.ImageAnnotations``, one per frame: boxes as line loops
  (on-track objects red), a text label per box with the chosen estimators' distances, the
  found rails as line strips, the track extrapolated beyond them dashed (a line list);
- ``/distances``: JSON, one message per object per frame, with one number per estimator under
  ``distance_m`` (null where the estimator gave none) and the reason under ``reason``;
  plottable in the Plot panel as ``/distances{object==3}.distance_m.fuzzyh``;
- ``/camera/pitch``: JSON, one message per frame: the frame's pitch offset in pixels under
  ``pitch_offset_px`` (null when unknown) and under ``reason`` why it is unknown or ``held``
  (see fuzzyh_batch.motion); plottable as ``/camera/pitch.pitch_offset_px``;
- ``/calibration``: JSON, the calibration file's content, once at the first frame's time
  (also attached as a file and as a metadata record);
- ``/tracks`` (with a tracker): JSON, one message per hit of every confirmed track, with its raw
  and smoothed distances per estimator and the smoothed rate; smoothing needs the whole
  recording, so these are written at its end, each with its own frame's log time (MCAP readers
  order messages by log time, whatever the order in the file); the tracks' summaries (as in
  ``<recording>.tracks.csv``) are a metadata record ``tracks``.

Beside each MCAP, ``<recording>.layout.json`` (parameter ``layout``) is a Foxglove layout with
these topics: the image with its annotations, the distances plotted (the tracks' smoothed ones
with a tracker), the raw records.

Every message is stamped (log and publish time, and the ``timestamp`` fields) with the
frame's own ``timestamp_ns``, never the wall clock.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Literal

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.Point2_pb2 import Point2
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.TextAnnotation_pb2 import TextAnnotation
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import build_file_descriptor_set
from pydantic import Field

from fuzzyh_batch import __version__
from fuzzyh_batch.errors import StageError
from fuzzyh_batch.stages import OutputFiles
from fuzzyh_batch.types import FrameResult, RecordingInfo, Tracks
from fuzzyh_batch.writers import annotate
from fuzzyh_batch.writers.foxglove_layout import layout as foxglove_layout
from fuzzyh_batch.writers.images import encode_compressed, frame_pixels, raw_encoding
from fuzzyh_batch.writers.viewer_common import ViewerParams, field_names, jsonable, load_calibration

STAGE = "writer 'mcap'"
TOPIC_IMAGE = "/camera/image"
TOPIC_ANNOTATIONS = "/camera/annotations"
TOPIC_DISTANCES = "/distances"
TOPIC_CALIBRATION = "/calibration"
TOPIC_PITCH = "/camera/pitch"
TOPIC_TRACKS = "/tracks"
FRAME_ID = "camera"
LAYOUT_SUFFIX = ".layout.json"
DISTANCE_SCHEMA_NAME = "fuzzyh_batch.ObjectDistance"
TRACK_SCHEMA_NAME = "fuzzyh_batch.TrackState"
CALIBRATION_SCHEMA_NAME = "fuzzyh_batch.Calibration"
PITCH_SCHEMA_NAME = "fuzzyh_batch.CameraPitch"
PITCH_SCHEMA = {
    "title": PITCH_SCHEMA_NAME,
    "description": "how far the frame's picture moved vertically against the calibration (+ = the scene lower)",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "recording": {"type": "string"},
        "frame": {"type": "integer"},
        "pitch_offset_px": {"type": ["number", "null"], "description": "pixels"},
        "reason": {"type": ["string", "null"], "description": "why the offset is unknown, or 'held' (the last frame's)"},
    },
}

_ANNOTATIONS_HAVE_TIMESTAMP = "timestamp" in ImageAnnotations.DESCRIPTOR.fields_by_name
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


class McapParams(ViewerParams):
    chunk_compression: Literal["lz4", "zstd", "none"] = Field(
        "lz4", description="compression of the MCAP chunks (lz4 is fast, zstd smaller)"
    )
    chunk_size: int = Field(4 * 1024 * 1024, ge=1024, description="target size of an MCAP chunk, in bytes")
    layout: bool = Field(
        True,
        description="also write <recording>.layout.json beside the MCAP: a Foxglove layout (image with the "
        "annotations, the distances plotted, the tracks' smoothed ones with a tracker) to import with "
        "Layouts > Import from file",
    )


def _stamp(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _colour(rgb: tuple[float, float, float], alpha: float = 1.0) -> Color:
    return Color(r=rgb[0], g=rgb[1], b=rgb[2], a=alpha)


def _json_number(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _per_estimator(estimators: list[str], kind: str, description: str) -> dict:
    keys = field_names(estimators)
    return {
        "type": "object",
        "properties": {keys[e]: {"type": [kind, "null"], "title": e, "description": description} for e in estimators},
    }


def track_schema(estimators: list[str]) -> dict:
    """JSON Schema of a ``/tracks`` message: one hit of one confirmed track."""
    return {
        "title": TRACK_SCHEMA_NAME,
        "description": "one hit (detection) of a confirmed track, with raw and smoothed distances",
        "type": "object",
        "properties": {
            "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
            "recording": {"type": "string"},
            "frame": {"type": "integer"},
            "track": {"type": "integer"},
            "object": {"type": "integer", "description": "index of the detection in its frame"},
            "label": {"type": "string"},
            "on_track": {"type": ["boolean", "null"]},
            "distance_m": _per_estimator(estimators, "number", "raw distance, metres"),
            "smoothed_m": _per_estimator(estimators, "number", "smoothed distance, metres"),
            "rate_mps": _per_estimator(estimators, "number", "smoothed rate of change of distance, m/s (negative: closing)"),
        },
    }


def distance_schema(estimators: list[str], tracked: bool = False) -> dict:
    """JSON Schema of a ``/distances`` message for these estimator names (keys from
    :func:`field_names`, each titled with the estimator's own name); ``tracked`` adds the
    ``track`` field."""
    keys = field_names(estimators)
    schema = {
        "title": DISTANCE_SCHEMA_NAME,
        "description": "one detected object in one frame, with every estimator's distance",
        "type": "object",
        "properties": {
            "timestamp": {
                "type": "object",
                "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
            },
            "recording": {"type": "string"},
            "frame": {"type": "integer"},
            "object": {"type": "integer", "description": "track id, or the index in the frame for an untracked detection"},
            "label": {"type": "string"},
            "score": {"type": "number"},
            "on_track": {"type": ["boolean", "null"]},
            "foot_u": {"type": "number"},
            "foot_v": {"type": "number"},
            "distance_m": {
                "type": "object",
                "properties": {keys[e]: {"type": ["number", "null"], "title": e, "description": "metres"} for e in estimators},
            },
            "reason": {
                "type": "object",
                "properties": {keys[e]: {"type": ["string", "null"], "title": e} for e in estimators},
            },
        },
    }
    if tracked:
        schema["properties"]["object"]["description"] = "index of the detection in its frame"
        schema["properties"]["track"] = {"type": ["integer", "null"], "description": "confirmed track id, null for none (yet)"}
    return schema


class McapWriter:
    """Writes one ``<recording id>.mcap`` per recording (see the module docstring)."""

    def __init__(self, params: McapParams):
        self.params = params
        self._file = None
        self._writer: Writer | None = None
        self._path: Path | None = None
        self._wrote_first = False
        self._calibration: tuple[bytes, dict] | None = None
        self._tracked = False

    # -- lifecycle -------------------------------------------------------------------------
    def open(self, recording: RecordingInfo, outputs: OutputFiles) -> None:
        p = self.params
        known = recording.estimator_names
        annotate.check_label_estimators(STAGE, p.estimators_in_labels, known)
        if p.calibration is not None:
            self._calibration = load_calibration(STAGE, p.calibration)
        self._path = outputs.path(f"{recording.id}.mcap")
        if p.layout:
            tracks_topic = TOPIC_TRACKS if recording.tracker is not None else None
            doc = foxglove_layout(TOPIC_IMAGE, TOPIC_ANNOTATIONS, TOPIC_DISTANCES, list(known), recording.pipeline_name, tracks_topic)
            outputs.path(f"{recording.id}{LAYOUT_SUFFIX}").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        self._file = open(self._path, "wb")
        self._writer = w = Writer(self._file, chunk_size=p.chunk_size, compression=_COMPRESSION[p.chunk_compression])
        w.start(profile="", library=f"fuzzyh-batch {__version__}")
        image_type = RawImage if p.image_format == "raw" else CompressedImage
        self._image_channel = self._protobuf_channel(TOPIC_IMAGE, image_type)
        self._annotation_channel = self._protobuf_channel(TOPIC_ANNOTATIONS, ImageAnnotations)
        estimators = list(known)
        self._estimators = estimators
        self._recording = recording.id
        self._tracked = recording.tracker is not None
        self._keys = field_names(estimators)
        self._distance_channel = self._json_channel(
            TOPIC_DISTANCES, DISTANCE_SCHEMA_NAME, distance_schema(estimators, self._tracked)
        )
        self._pitch_channel = self._json_channel(TOPIC_PITCH, PITCH_SCHEMA_NAME, PITCH_SCHEMA)
        self._calibration_channel = None
        if self._calibration is not None:
            schema = {"title": CALIBRATION_SCHEMA_NAME, "type": "object"}
            self._calibration_channel = self._json_channel(TOPIC_CALIBRATION, CALIBRATION_SCHEMA_NAME, schema)
        w.add_metadata(
            "recording",
            {
                "id": recording.id,
                "source": "" if recording.path is None else str(recording.path),
                "pipeline": recording.pipeline_name,
                "estimators": ",".join(estimators),
                "distance_fields": ",".join(self._keys[e] for e in estimators),
                "writer": f"fuzzyh-batch {__version__}",
            },
        )

    def write(self, result: FrameResult) -> None:
        w = self._writer
        frame = result.frame
        t = frame.timestamp_ns
        if t < 0:  # MCAP times are unsigned nanoseconds
            raise StageError(f"{STAGE}: frame {frame.index} of {frame.recording!r} has a negative timestamp ({t} ns)")
        if not self._wrote_first:
            self._wrote_first = True
            self._write_calibration(t)
        stamp = _stamp(t)
        w.add_message(self._image_channel, t, self._image_message(result, stamp).SerializeToString(), t)
        w.add_message(self._annotation_channel, t, self._annotations(result, stamp).SerializeToString(), t)
        for payload in self._distance_messages(result, stamp):
            w.add_message(self._distance_channel, t, payload, t)
        w.add_message(self._pitch_channel, t, self._pitch_message(result, stamp), t)

    def finish(self, tracks: Tracks) -> None:
        """The tracks, known at the end of the recording: a ``/tracks`` message per hit at its
        frame's log time, and their summaries as the metadata record ``tracks``."""
        w = self._writer
        if w is None:
            return
        estimators = self._estimators
        channel = self._json_channel(TOPIC_TRACKS, TRACK_SCHEMA_NAME, track_schema(estimators))
        keys = field_names(estimators)
        summaries = {}
        for track in tracks:
            raw = {e: track.distance.get(e, np.full(len(track), np.nan)).tolist() for e in estimators}
            smooth = {e: track.smoothed.get(e, np.full(len(track), np.nan)).tolist() for e in estimators}
            rate = {e: track.rate_mps.get(e, np.full(len(track), np.nan)).tolist() for e in estimators}
            on_track = track.on_track.tolist()
            for k, (frame, t, index) in enumerate(zip(track.frame.tolist(), track.timestamp_ns.tolist(), track.detection.tolist())):
                msg = {
                    "timestamp": {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000},
                    "recording": self._recording, "frame": frame, "track": track.id, "object": index,
                    "label": track.label, "on_track": None if on_track[k] < 0 else bool(on_track[k]),
                    "distance_m": {keys[e]: _json_number(raw[e][k]) for e in estimators},
                    "smoothed_m": {keys[e]: _json_number(smooth[e][k]) for e in estimators},
                    "rate_mps": {keys[e]: _json_number(rate[e][k]) for e in estimators},
                }  # fmt: skip
                w.add_message(channel, t, json.dumps(msg, allow_nan=False).encode(), t)
            summaries[str(track.id)] = json.dumps(jsonable(track.summary(estimators, tracks.closing_from)), allow_nan=False)
        w.add_metadata("tracks", summaries)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.finish()
            self._writer = None
        if self._file is not None:
            self._file.close()
            self._file = None

    def abort(self) -> None:
        """The recording failed: finish the file if possible, so that the runner's leftover
        ``.partial`` file is a valid MCAP up to the failure, for inspection."""
        try:
            self.close()
        except Exception:  # the file is broken beyond finishing; the recording failed anyway
            self._writer = None
            if self._file is not None:
                self._file.close()
                self._file = None

    # -- channels ----------------------------------------------------------------------------
    def _protobuf_channel(self, topic: str, message_type) -> int:
        fds = build_file_descriptor_set(message_type)
        schema_id = self._writer.register_schema(
            name=message_type.DESCRIPTOR.full_name, encoding="protobuf", data=fds.SerializeToString()
        )
        return self._writer.register_channel(topic=topic, message_encoding="protobuf", schema_id=schema_id)

    def _json_channel(self, topic: str, name: str, schema: dict) -> int:
        schema_id = self._writer.register_schema(name=name, encoding="jsonschema", data=json.dumps(schema).encode())
        return self._writer.register_channel(topic=topic, message_encoding="json", schema_id=schema_id)

    # -- messages ----------------------------------------------------------------------------
    def _image_message(self, result: FrameResult, stamp: Timestamp):
        p = self.params
        pixels = frame_pixels(result.frame, p.image_source)
        if p.image_format == "raw":
            encoding = raw_encoding(pixels)
            if encoding is None:
                raise StageError(
                    f"{STAGE}: image_format 'raw' cannot store a {pixels.dtype} image of shape {pixels.shape} "
                    f"(recording {result.frame.recording!r}, frame {result.frame.index})"
                )
            h, w = pixels.shape[:2]
            data = pixels.astype(pixels.dtype.newbyteorder("<"), copy=False).tobytes()
            return RawImage(
                timestamp=stamp, frame_id=FRAME_ID, width=w, height=h, encoding=encoding,
                step=len(data) // h, data=data,
            )  # fmt: skip
        if p.image_format == "jpeg" or pixels.dtype in (np.uint8, np.uint16):
            data = encode_compressed(pixels, p.image_format, p.jpeg_quality, p.png_compression)
            return CompressedImage(timestamp=stamp, frame_id=FRAME_ID, data=data, format=p.image_format)
        raise StageError(
            f"{STAGE}: image_format 'png' cannot store a {pixels.dtype} image (recording "
            f"{result.frame.recording!r}, frame {result.frame.index})"
        )

    def _annotations(self, result: FrameResult, stamp: Timestamp) -> ImageAnnotations:
        overlay = annotate.overlay_for(result, self.params.estimators_in_labels, self._tracked)
        points, texts = annotate.annotation_items(overlay, (result.frame.width, result.frame.height))
        background = _colour(annotate.COLOUR_TEXT_BACKGROUND, annotate.TEXT_BACKGROUND_ALPHA)
        msg = ImageAnnotations(
            points=[
                PointsAnnotation(
                    timestamp=stamp, type=p.type, outline_color=_colour(p.colour), thickness=p.thickness,
                    points=[Point2(x=float(x), y=float(y)) for x, y in p.points],
                )
                for p in points
            ],
            texts=[
                TextAnnotation(
                    timestamp=stamp, position=Point2(x=t.position[0], y=t.position[1]), text=t.text,
                    font_size=t.font_size, text_color=_colour(t.colour), background_color=background,
                )
                for t in texts
            ],
        )  # fmt: skip
        if _ANNOTATIONS_HAVE_TIMESTAMP:  # newer schema: one stamp for the whole message
            msg.timestamp.CopyFrom(stamp)
        return msg

    def _distance_messages(self, result: FrameResult, stamp: Timestamp) -> list[bytes]:
        dets = result.detections
        if not len(dets):
            return []
        ids = annotate.object_ids(result, self._tracked)
        tracks = annotate.track_ids(result) if self._tracked else None
        feet = dets.foot_points
        missing = [n for n in result.estimates if n not in self._keys]
        if missing:  # estimators the recording info did not name: same rule, existing keys kept
            self._keys = field_names([*self._keys, *missing])
        keys = self._keys
        estimates = list(result.estimates.items())
        frame = result.frame
        ts = {"sec": stamp.seconds, "nsec": stamp.nanos}
        out = []
        for i in range(len(dets)):
            msg = {
                "timestamp": ts,
                "recording": frame.recording,
                "frame": frame.index,
                "object": ids[i],
                "label": str(dets.label[i]),
                "score": float(dets.score[i]),
                "on_track": None if result.on_track is None else bool(result.on_track[i]),
                "foot_u": float(feet[i, 0]),
                "foot_v": float(feet[i, 1]),
                "distance_m": {keys[n]: _json_number(e.metres[i]) for n, e in estimates},
                "reason": {keys[n]: (None if e.reasons[i] is None else str(e.reasons[i])) for n, e in estimates},
            }
            if tracks is not None:
                msg["track"] = tracks[i]
            out.append(json.dumps(msg, allow_nan=False).encode())
        return out

    @staticmethod
    def _pitch_message(result: FrameResult, stamp: Timestamp) -> bytes:
        rails = result.rails
        offset = None if rails is None or rails.pitch_offset_px is None else _json_number(rails.pitch_offset_px)
        reason = "no_rails" if rails is None else rails.pitch_reason
        msg = {
            "timestamp": {"sec": stamp.seconds, "nsec": stamp.nanos},
            "recording": result.frame.recording,
            "frame": result.frame.index,
            "pitch_offset_px": offset,
            "reason": reason,
        }
        return json.dumps(msg, allow_nan=False).encode()

    # -- calibration -------------------------------------------------------------------------
    def _write_calibration(self, t: int) -> None:
        if self._calibration is None:
            return
        raw, content = self._calibration
        name = Path(self.params.calibration).name
        self._writer.add_attachment(create_time=0, log_time=t, name=name, media_type="application/yaml", data=raw)
        self._writer.add_metadata("calibration", {"file": name, "yaml": raw.decode("utf-8", errors="replace")})
        payload = json.dumps(jsonable(content), allow_nan=False).encode()
        self._writer.add_message(self._calibration_channel, t, payload, t)
