"""The rosbag2 writer: a ROS 2 MCAP bag read back with rosbags' AnyReader, and independently
with pybag (which decodes CDR from the definitions stored in the bag) and the mcap reader."""

from __future__ import annotations

import math
from collections import defaultdict

import cv2
import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from pybag.mcap_reader import McapFileReader
from rosbags.highlevel import AnyReader

from support_writer_results import make_results, run_writer

from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.writers.rosbag2_writer import Rosbag2Params, ros_field_names

TOPICS = {"/camera/image/compressed", "/camera/annotations", "/distances", "/calibration"}


def write_bag(tmp_path, results=None, **params):
    results = make_results() if results is None else results
    writer = get_registry().get("writer", "rosbag2").build(Rosbag2Params(**params))
    (bag,) = run_writer(writer, results, tmp_path / "out")
    return bag, results


@pytest.fixture
def calibration(tmp_path):
    path = tmp_path / "site.yaml"
    path.write_text("image_size: [640, 480]\ngauge_m: 1.435\n")
    return path


def test_bag_reads_back_with_rosbags(tmp_path, calibration):
    bag, results = write_bag(tmp_path, calibration=calibration, image_format="png")
    assert bag.name == "rec01_ros2.mcap" and bag.is_file()
    assert sorted(p.name for p in bag.parent.iterdir()) == ["rec01_ros2.mcap"]  # no scratch folder left
    times = [r.frame.timestamp_ns for r in results]
    with open(bag, "rb") as f:  # the bag's metadata travels inside the file
        (record,) = [m for m in make_reader(f).iter_metadata() if m.name == "rosbag2"]
    meta = yaml.safe_load(record.metadata["serialized_metadata"])
    assert [f["path"] for f in meta["files"]] == ["rec01_ros2.mcap"]
    assert meta["custom_data"]["calibration"] == calibration.read_text()
    assert meta["custom_data"]["distance_fields"] == "homography,fuzzyh"
    by_topic = defaultdict(list)
    with AnyReader([bag]) as reader:
        assert {c.topic for c in reader.connections} == TOPICS
        for conn, t, raw in reader.messages():
            by_topic[conn.topic].append((t, reader.deserialize(raw, conn.msgtype)))
    images = by_topic["/camera/image/compressed"]
    assert [t for t, _ in images] == times
    assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in images] == times
    assert images[0][1].format == "mono8; png compressed "
    decoded = cv2.imdecode(images[0][1].data, cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(decoded, results[0].frame.image)
    anns = by_topic["/camera/annotations"]
    assert [t for t, _ in anns] == times
    loops = [p for p in anns[0][1].points if p.type == 2]
    assert len(loops) == 2 and len([p for p in anns[0][1].points if p.type == 3]) == 2
    assert "fuzzyh: 490 m" in [x.text for x in anns[0][1].texts]
    dists = by_topic["/distances"]
    assert [t for t, _ in dists] == times
    first = dists[0][1].objects
    assert [o.object for o in first] == [3, 7] and [o.on_track for o in first] == [1, 0]
    assert first[0].distance_m.homography == 500.0 and first[0].distance_m.fuzzyh == 490.0
    assert math.isnan(first[1].distance_m.fuzzyh) and first[1].reason.fuzzyh == "above_horizon"
    assert len(dists[2][1].objects) == 0 and [o.on_track for o in dists[3][1].objects] == [-1, -1]
    (cal_t, cal), = by_topic["/calibration"]
    assert cal_t == times[0] and cal.data == calibration.read_text()


def test_bag_reads_back_with_pybag_and_the_mcap_reader(tmp_path):
    results = make_results(n=3, size=(160, 120), bit16=True)
    storage, _ = write_bag(tmp_path, results, image_format="raw", image_source="raw", compression="zstd")
    with open(storage, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
        assert schemas["/camera/image"].name == "sensor_msgs/msg/Image"
        assert schemas["/camera/annotations"].name == "foxglove_msgs/msg/ImageAnnotations"
        assert all(s.encoding == "ros2msg" for s in schemas.values())
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        times = [(m.log_time, m.publish_time) for _, _, m in reader.iter_messages(topics=["/camera/image"])]
    assert times == [(r.frame.timestamp_ns, r.frame.timestamp_ns) for r in results]
    with McapFileReader.from_file(storage) as reader:
        images = list(reader.messages("/camera/image"))
        anns = list(reader.messages("/camera/annotations"))
        dists = list(reader.messages("/distances"))
    assert [m.log_time for m in images] == [r.frame.timestamp_ns for r in results]
    img = images[1].data
    assert (img.encoding, img.width, img.height, img.step) == ("mono16", 160, 120, 320)
    counts = np.frombuffer(bytes(img.data), "<u2" if not img.is_bigendian else ">u2").reshape(120, 160)
    np.testing.assert_array_equal(counts, results[1].frame.raw)
    assert len([p for p in anns[0].data.points if p.type == 2]) == 2
    assert dists[0].data.objects[0].distance_m.homography == 500.0


def test_ros_field_names_are_valid_ros_identifiers():
    assert ros_field_names(["H400-950", "FuzzyH", "2d", "h400_950"]) == {
        "H400-950": "h400_950", "FuzzyH": "fuzzyh", "2d": "e_2d", "h400_950": "h400_950_2",
    }  # fmt: skip


def test_the_rosbag_reader_reads_the_frames_back(tmp_path):
    """A run's bag is an input for another run: same pixels, same times."""
    bag, results = write_bag(tmp_path, make_results(n=3, size=(160, 120)), image_format="png")
    spec = get_registry().get("reader", "rosbag")
    reader = spec.build(spec.params())
    assert reader.recordings(bag) == [bag]
    source = reader.open(bag)
    frames = list(source)
    source.close()
    assert [f.timestamp_ns for f in frames] == [r.frame.timestamp_ns for r in results]
    for f, r in zip(frames, results):
        np.testing.assert_array_equal(f.image, r.frame.image)


def test_a_leftover_scratch_folder_of_a_failed_run_is_replaced(tmp_path):
    results = make_results(n=2, size=(64, 48))
    stale = tmp_path / "out" / "rec01_ros2.mcap.partial.bag"
    (stale / "junk").mkdir(parents=True)
    bag, _ = write_bag(tmp_path, results)
    assert not stale.exists()
    with AnyReader([bag]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections}["/distances"] == 2
