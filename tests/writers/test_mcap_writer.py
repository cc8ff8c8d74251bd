"""The mcap writer: read back with the mcap library and with an independent MCAP reader (pybag)."""

from __future__ import annotations

import json
from collections import defaultdict

import cv2
import numpy as np
import pytest
from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from pybag.mcap.record_reader import McapRecordReaderFactory
from pydantic import ValidationError

from support_writer_results import ESTIMATORS, make_results, recording_info, run_writer

from fuzzyh_batch.errors import StageError
from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.runner.outputs import AtomicOutputs
from fuzzyh_batch.writers import annotate
from fuzzyh_batch.writers.foxglove_layout import layout as foxglove_layout
from fuzzyh_batch.writers.mcap_writer import McapParams, McapWriter, distance_schema
from fuzzyh_batch.writers.viewer_common import field_names
from fuzzyh_batch.types import Rails

TOPICS = {"/camera/image", "/camera/annotations", "/distances", "/camera/pitch"}


def write_mcap(tmp_path, results=None, **params):
    results = make_results() if results is None else results
    writer = get_registry().get("writer", "mcap").build(McapParams(**params))
    written = run_writer(writer, results, tmp_path / "out")
    path = next(p for p in written if p.suffix == ".mcap")
    return path, results


class JsonDecoderFactory(McapDecoderFactory):
    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


def decode_protobuf(schema, data):
    """Decode with a message class built from the FileDescriptorSet stored in the file."""
    pool = descriptor_pool.DescriptorPool()
    fds = FileDescriptorSet.FromString(schema.data)
    for fd in fds.file:
        pool.Add(fd)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    return cls.FromString(data)


def test_round_trip_with_the_mcap_reader(tmp_path):
    path, results = write_mcap(tmp_path, image_format="png")
    assert path.name == "rec01.mcap"
    frame_times = [r.frame.timestamp_ns for r in results]
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(channels) == TOPICS
        schemas = {t: summary.schemas[c.schema_id] for t, c in channels.items()}
        assert schemas["/camera/image"].name == "foxglove.CompressedImage"
        assert schemas["/camera/annotations"].name == "foxglove.ImageAnnotations"
        assert schemas["/distances"].encoding == "jsonschema"
        props = json.loads(schemas["/distances"].data)["properties"]["distance_m"]["properties"]
        assert list(props) == list(ESTIMATORS)
        assert reader.get_header().profile == ""

        by_topic = defaultdict(list)
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert message.log_time == message.publish_time
            by_topic[channel.topic].append((message.log_time, decoded))

    images = by_topic["/camera/image"]
    annotations = by_topic["/camera/annotations"]
    assert [t for t, _ in images] == frame_times
    assert [t for t, _ in annotations] == frame_times
    for (t, img), (_, ann), r in zip(images, annotations, results):
        assert img.timestamp.seconds * 10**9 + img.timestamp.nanos == t
        assert img.format == "png" and img.frame_id == "camera"
        decoded = cv2.imdecode(np.frombuffer(img.data, np.uint8), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(decoded, r.frame.image)  # png is lossless
        loops = [p for p in ann.points if p.type == p.LINE_LOOP]
        strips = [p for p in ann.points if p.type == p.LINE_STRIP]
        assert len(loops) == len(r.detections)
        assert len(strips) == (0 if r.rails is None else 2)
        for loop, xyxy in zip(loops, r.detections.xyxy):
            xs = sorted({p.x for p in loop.points})
            ys = sorted({p.y for p in loop.points})
            assert xs == pytest.approx([xyxy[0], xyxy[2]]) and ys == pytest.approx([xyxy[1], xyxy[3]])
            assert all(p.timestamp.seconds * 10**9 + p.timestamp.nanos == t for p in ann.points)
            assert all(x.timestamp.seconds * 10**9 + x.timestamp.nanos == t for x in ann.texts)
            if "timestamp" in ann.DESCRIPTOR.fields_by_name:
                assert ann.timestamp.seconds * 10**9 + ann.timestamp.nanos == t
        if r.on_track is not None and len(r.detections):
            colours = [(round(p.outline_color.r, 2), round(p.outline_color.g, 2)) for p in loops]
            assert colours[0] == (round(annotate.COLOUR_ON_TRACK[0], 2), round(annotate.COLOUR_ON_TRACK[1], 2))
            assert colours[1] == (round(annotate.COLOUR_OFF_TRACK[0], 2), round(annotate.COLOUR_OFF_TRACK[1], 2))

    # frame 0: labels show every estimator's distance, NaN as "-"
    texts0 = [t.text for t in annotations[0][1].texts]
    assert "person #3 0.90" in texts0 and "homography: 500 m" in texts0 and "fuzzyh: 490 m" in texts0
    assert "fuzzyh: -" in texts0

    distances = by_topic["/distances"]
    assert len(distances) == sum(len(r.detections) for r in results)
    first = [d for t, d in distances if t == frame_times[0]]
    assert [d["object"] for d in first] == [3, 7]
    assert first[0]["distance_m"] == {"homography": 500.0, "fuzzyh": 490.0}
    assert first[1]["distance_m"] == {"homography": 120.0, "fuzzyh": None}
    assert first[1]["reason"]["fuzzyh"] == "above_horizon"
    assert first[0]["on_track"] is True and first[1]["on_track"] is False
    no_rails = [d for t, d in distances if t == frame_times[3]]
    assert all(d["on_track"] is None for d in no_rails)

    # one pitch message per frame: the rails' offset, or why there is none
    pitch = by_topic["/camera/pitch"]
    assert [t for t, _ in pitch] == frame_times
    for (_, msg), r in zip(pitch, results):
        assert msg["frame"] == r.frame.index
        if r.rails is None:
            assert msg["pitch_offset_px"] is None and msg["reason"] == "no_rails"
        else:
            assert msg["pitch_offset_px"] == r.rails.pitch_offset_px and msg["reason"] == r.rails.pitch_reason
    assert {m["reason"] for _, m in pitch} == {None, "few_near_rows", "no_rails"}


def test_independent_reader_pybag_reads_the_same_file(tmp_path):
    path, results = write_mcap(tmp_path, image_format="jpeg", chunk_compression="zstd")
    frame_times = [r.frame.timestamp_ns for r in results]
    reader = McapRecordReaderFactory.from_file(path, enable_crc_check=True)
    try:
        channels = {c.topic: c for c in reader.get_channels().values()}
        assert set(channels) == TOPICS
        schemas = reader.get_schemas()
        image_schema = schemas[channels["/camera/image"].schema_id]
        ann_schema = schemas[channels["/camera/annotations"].schema_id]
        assert (image_schema.name, image_schema.encoding) == ("foxglove.CompressedImage", "protobuf")
        images = list(reader.get_messages(channels["/camera/image"].id))
        anns = list(reader.get_messages(channels["/camera/annotations"].id))
        dists = list(reader.get_messages(channels["/distances"].id))
        assert [m.log_time for m in images] == frame_times == [m.publish_time for m in images]
        assert [m.log_time for m in anns] == frame_times
        img = decode_protobuf(image_schema, images[0].data)
        assert img.format == "jpeg"
        pixels = cv2.imdecode(np.frombuffer(img.data, np.uint8), cv2.IMREAD_UNCHANGED)
        assert pixels.shape == results[0].frame.image.shape
        assert np.abs(pixels.astype(int) - results[0].frame.image).mean() < 2.0
        ann = decode_protobuf(ann_schema, anns[4].data)
        assert len([p for p in ann.points if p.type == p.LINE_LOOP]) == 2
        assert json.loads(dists[0].data)["distance_m"]["homography"] == 500.0
        (meta,) = reader.get_metadata("recording")
        assert meta.metadata["id"] == "rec01" and meta.metadata["estimators"] == "homography,fuzzyh"
    finally:
        reader.close()


def test_raw_mono16_and_png16_keep_the_radiometric_counts(tmp_path):
    results = make_results(n=3, size=(160, 120), bit16=True)
    path, _ = write_mcap(tmp_path / "raw", results, image_format="raw", image_source="raw")
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        images = [d for _, c, _, d in reader.iter_decoded_messages(topics=["/camera/image"])]
    assert [i.encoding for i in images] == ["mono16"] * 3
    assert (images[1].width, images[1].height, images[1].step) == (160, 120, 320)
    np.testing.assert_array_equal(np.frombuffer(images[1].data, "<u2").reshape(120, 160), results[1].frame.raw)

    path, _ = write_mcap(tmp_path / "png", results, image_format="png", image_source="raw")
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        images = [d for _, c, _, d in reader.iter_decoded_messages(topics=["/camera/image"])]
    decoded = cv2.imdecode(np.frombuffer(images[2].data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert decoded.dtype == np.uint16
    np.testing.assert_array_equal(decoded, results[2].frame.raw)


def test_jpeg_of_16bit_counts_is_a_stretched_8bit_image(tmp_path):
    results = make_results(n=1, size=(160, 120), bit16=True)
    path, _ = write_mcap(tmp_path, results, image_format="jpeg", image_source="raw")
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        (img,) = [d for _, _, _, d in reader.iter_decoded_messages(topics=["/camera/image"])]
    pixels = cv2.imdecode(np.frombuffer(img.data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert pixels.dtype == np.uint8 and pixels.shape == (120, 160)
    assert pixels.min() <= 8 and pixels.max() >= 247


def test_raw_colour_frames_are_bgr8(tmp_path):
    results = make_results(n=2, size=(64, 48), colour=True)
    path, _ = write_mcap(tmp_path, results, image_format="raw")
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        (img, _) = [d for _, _, _, d in reader.iter_decoded_messages(topics=["/camera/image"])]
    assert img.encoding == "bgr8" and img.step == 64 * 3
    np.testing.assert_array_equal(np.frombuffer(img.data, np.uint8).reshape(48, 64, 3), results[0].frame.image)


def test_calibration_is_attached_as_file_metadata_and_message(tmp_path):
    calib = tmp_path / "site.yaml"
    calib.write_text("image_size: [640, 480]\ngauge_m: 1.435\nmatrices:\n  H400-950: {h: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}\n")
    path, results = write_mcap(tmp_path, calibration=calib, estimators_in_labels=["fuzzyh"])
    with open(path, "rb") as f:
        reader = make_reader(f)
        (attachment,) = list(reader.iter_attachments())
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        cal_msgs = [(m.log_time, json.loads(m.data)) for _, _, m in reader.iter_messages(topics=["/calibration"])]
        texts = [
            DecoderFactory().decoder_for("protobuf", s)(m.data)
            for s, _, m in reader.iter_messages(topics=["/camera/annotations"])
        ][0].texts
    assert attachment.name == "site.yaml" and attachment.data == calib.read_bytes()
    assert attachment.log_time == results[0].frame.timestamp_ns
    assert metadata["calibration"]["yaml"] == calib.read_text()
    assert cal_msgs == [(results[0].frame.timestamp_ns, {"image_size": [640, 480], "gauge_m": 1.435, "matrices": {"H400-950": {"h": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}}})]
    # only the chosen estimator in the labels
    labels = [t.text for t in texts]
    assert "fuzzyh: 490 m" in labels and not any(t.startswith("homography") for t in labels)


def test_distance_keys_are_plottable_field_names():
    assert field_names(["H400-950", "fuzzyh", "H400_950", "pin hole"]) == {
        "H400-950": "H400_950", "fuzzyh": "fuzzyh", "H400_950": "H400_950_2", "pin hole": "pin_hole",
    }  # fmt: skip
    props = distance_schema(["H400-950"])["properties"]["distance_m"]["properties"]
    assert props == {"H400_950": {"type": ["number", "null"], "title": "H400-950", "description": "metres"}}


def test_user_errors_are_one_line_stage_errors(tmp_path):
    writer = McapWriter(McapParams(estimators_in_labels=["fuzzy"]))
    with pytest.raises(StageError, match=r"writer 'mcap': estimators_in_labels names 'fuzzy'.*\(homography, fuzzyh\)"):
        writer.open(recording_info(), AtomicOutputs(tmp_path))

    bad = tmp_path / "bad.yaml"
    bad.write_text("- just\n- a list\n")
    writer = McapWriter(McapParams(calibration=bad))
    with pytest.raises(StageError, match=r"calibration file .*bad.yaml \(key 'calibration'\) is not a YAML mapping"):
        writer.open(recording_info(), AtomicOutputs(tmp_path))

    results = make_results(n=1, size=(32, 24))
    results[0].frame.image = results[0].frame.image.astype(np.float32)
    writer = McapWriter(McapParams(image_format="raw"))
    outputs = AtomicOutputs(tmp_path / "f")
    writer.open(recording_info(), outputs)
    with pytest.raises(StageError, match="image_format 'raw' cannot store a float32 image"):
        writer.write(results[0])
    writer.abort()
    partial = next(p for p in outputs.leftovers() if p.name.endswith(".mcap.partial"))  # still a readable MCAP for inspection
    with open(partial, "rb") as f:
        assert {c.topic for c in make_reader(f).get_summary().channels.values()} == TOPICS

    writer = McapWriter(McapParams())
    writer.open(recording_info(), AtomicOutputs(tmp_path / "neg"))
    results[0].frame.timestamp_ns = -5
    with pytest.raises(StageError, match="negative timestamp"):
        writer.write(results[0])
    writer.abort()

    with pytest.raises(ValidationError):
        McapParams(image_format="bmp")
    with pytest.raises(ValidationError):
        McapParams(jpeg_quality=0)


def test_a_foxglove_layout_beside_the_mcap_shows_its_topics(tmp_path):
    """The layout names the image and annotation topics the file has and plots every
    estimator's distance by the message path the file's records answer to."""
    path, results = write_mcap(tmp_path)
    layout_path = path.with_name("rec01.layout.json")
    layout = json.loads(layout_path.read_text())
    panels = layout["configById"]
    image = next(v for k, v in panels.items() if k.startswith("Image!"))
    assert image["imageMode"]["imageTopic"] == "/camera/image"
    assert image["imageMode"]["annotations"] == {"/camera/annotations": {"visible": True}}
    plot = next(v for k, v in panels.items() if k.startswith("Plot!"))
    keys = field_names(list(ESTIMATORS))
    assert [p["value"] for p in plot["paths"]] == [f"/distances.distance_m.{keys[e]}" for e in ESTIMATORS]
    # every panel of the config is in the layout tree, and the tree names no other
    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])
    assert sorted(leaves(layout["layout"])) == sorted(panels)
    # the plotted paths exist in the file's records
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[JsonDecoderFactory()])
        record = next(d for _, c, _, d in reader.iter_decoded_messages(topics=["/distances"]))
    assert set(record["distance_m"]) == set(keys.values())
    # a tracked run's layout plots the tracks' smoothed distances
    tracked = foxglove_layout("/camera/image", "/camera/annotations", "/distances", list(ESTIMATORS), tracks_topic="/tracks")
    plot = next(v for k, v in tracked["configById"].items() if k.startswith("Plot!"))
    assert [p["value"] for p in plot["paths"]] == [f"/tracks.smoothed_m.{keys[e]}" for e in ESTIMATORS]
    # without it, only the MCAP
    writer = McapWriter(McapParams(layout=False))
    assert [p.name for p in run_writer(writer, results, tmp_path / "bare")] == ["rec01.mcap"]


def test_the_extrapolated_track_is_drawn_dashed_beyond_the_found_rails(tmp_path):
    results = make_results(n=2)
    h = results[0].frame.height
    found_top = 0.6 * h
    r = results[0]
    r.rails = Rails(r.rails.left, r.rails.right, found_top_row=found_top)  # found from 0.6 h down
    path, _ = write_mcap(tmp_path, results)
    with open(path, "rb") as f:
        reader = make_reader(f)
        anns = [decode_protobuf(s, m.data) for s, _, m in reader.iter_messages(topics=["/camera/annotations"])]
    extrapolated = lambda ann: [  # noqa: E731
        p for p in ann.points
        if p.type == p.LINE_LIST and round(p.outline_color.g, 2) == round(annotate.COLOUR_EXTRAPOLATED[1], 2)
    ]  # fmt: skip
    strips = [p for p in anns[0].points if p.type == p.LINE_STRIP]
    assert len(strips) == 2 and all(min(q.y for q in s.points) == pytest.approx(found_top) for s in strips)
    dashed = extrapolated(anns[0])
    assert len(dashed) == 2  # one per rail
    for rail in dashed:
        ys = [q.y for q in rail.points]
        assert len(ys) % 2 == 0 and len(ys) >= 8  # pairs of points: dashes with gaps between
        assert min(ys) == pytest.approx(0.35 * h) and max(ys) <= found_top + 1e-6
    assert extrapolated(anns[1]) == []  # every row found: nothing dashed
