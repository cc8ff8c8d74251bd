"""The rosbag reader on real third-party bags (tests/data, see tests/data/NOTICE)."""

from pathlib import Path

import cv2
import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from fuzzyh_batch.errors import RecordingError
from fuzzyh_batch.readers.rosbag import RosbagParams, RosbagReader

DATA = Path(__file__).resolve().parents[1] / "data"
ROS1 = DATA / "rosbag1"
ROS2 = DATA / "rosbag2"
CVIT = ROS1 / "ctu_cvit_compressed.bag"


def read_all(path, **params):
    with RosbagReader(RosbagParams(**params)).open(path) as source:
        frames = list(source)
        return frames, source


def test_raw_rgb8_frame_has_the_right_pixels():
    frames, source = read_all(ROS1 / "ctu_qoi_raw.bag")
    assert len(frames) == 1 and source.partial is None and not source.skipped
    frame = frames[0]
    assert frame.recording == "ctu_qoi_raw"
    assert frame.index == 0
    assert frame.timestamp_ns == 1648052479_616566426  # header stamp
    assert frame.image.shape == (480, 640, 3) and frame.image.dtype == np.uint8
    # the message bytes are RGB, row by row: the frame is the same pixels in BGR order
    with AnyReader([ROS1 / "ctu_qoi_raw.bag"]) as r:
        conn, _, raw = next(r.messages())
        msg = r.deserialize(raw, conn.msgtype)
    rgb = np.asarray(msg.data).reshape(480, 640, 3)
    np.testing.assert_array_equal(frame.image[..., ::-1], rgb)
    # the same camera frame (same stamp) was also recorded JPEG-compressed from BGR in another
    # bag: decoded independently by OpenCV it must agree up to JPEG error, colour order included
    jpeg_frames, _ = read_all(CVIT, topic="/spot/camera/hand_color/image/cv")
    assert jpeg_frames[0].timestamp_ns == frame.timestamp_ns
    jpeg = jpeg_frames[0].image.astype(int)
    diff = np.abs(jpeg - frame.image.astype(int))
    assert diff.mean() < 6.0  # lossy JPEG: about 5 grey levels on average
    np.testing.assert_allclose(jpeg.mean(axis=(0, 1)), frame.image.mean(axis=(0, 1)), atol=1.0)
    # with blue and red exchanged the two would disagree far more
    swapped = np.abs(jpeg - frame.image[..., ::-1].astype(int))
    assert swapped[..., 0].mean() > 1.5 * diff[..., 0].mean()


def test_the_four_compressed_topics_read():
    expected = {
        "/spot/depth/frontleft/image/cv": ((240, 424), np.uint16),  # "16UC1; png compressed "
        "/spot/camera/hand_mono/image/cv": (None, np.uint8),  # "mono8; jpeg compressed "
        "/spot/camera/frontleft/image/cv": (None, np.uint8),  # "mono8; jpeg compressed "
        "/spot/camera/hand_color/image/cv": ((480, 640, 3), np.uint8),  # "rgb8; jpeg compressed bgr8"
    }
    for topic, (shape, dtype) in expected.items():
        frames, source = read_all(CVIT, topic=topic)
        assert len(frames) == 1, topic
        assert not source.skipped and source.partial is None
        image = frames[0].image
        assert image.dtype == dtype, topic
        if shape is not None:
            assert image.shape == shape
        else:
            assert image.ndim == 2
    depth = read_all(CVIT, topic="/spot/depth/frontleft/image/cv")[0][0].image
    # real 16-bit depth data: values well beyond 8 bits
    assert depth.max() > 255


def test_16uc1_png_matches_an_independent_decode():
    frames, _ = read_all(CVIT, topic="/spot/depth/frontleft/image/cv")
    with AnyReader([CVIT]) as r:
        conn = next(c for c in r.connections if c.topic == "/spot/depth/frontleft/image/cv")
        _, _, raw = next(r.messages([conn]))
        msg = r.deserialize(raw, conn.msgtype)
    assert msg.format == "16UC1; png compressed "
    reference = cv2.imdecode(np.asarray(msg.data), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(frames[0].image, reference)


def test_several_image_topics_need_a_choice():
    with pytest.raises(RecordingError) as err:
        RosbagReader(RosbagParams()).open(CVIT)
    text = str(err.value)
    assert "several image topics" in text and "\n" not in text
    for topic in ("/spot/depth/frontleft/image/cv", "/spot/camera/hand_color/image/cv"):
        assert topic in text


def test_qoi_frame_is_skipped_as_undecodable():
    frames, source = read_all(ROS1 / "ctu_qoi_compressed.bag")
    assert frames == []
    assert source.skipped == {"undecodable": 1}
    assert source.partial is None


def test_bag_without_image_topic_lists_its_topics():
    with pytest.raises(RecordingError) as err:
        RosbagReader(RosbagParams()).open(ROS1 / "rosbagjs_example-lz4.bag")
    text = str(err.value)
    assert "no image topic" in text and "rosbagjs_example-lz4.bag" in text and "\n" not in text
    for topic in ("/rosout", "/tf", "/turtle1/pose", "/turtle2/cmd_vel", "/turtle1/color_sensor"):
        assert f"{topic} (" in text


def test_unknown_topic_error_lists_image_topics():
    with pytest.raises(RecordingError, match=r"'/nope' is not in the bag; image topics: /spot/camera"):
        RosbagReader(RosbagParams(topic="/nope")).open(CVIT)
    with pytest.raises(RecordingError, match="not an image topic"):
        RosbagReader(RosbagParams(topic="/tf")).open(ROS1 / "rosbagjs_example-lz4.bag")


@pytest.mark.parametrize("bag", ["test_bag_sqlite3", "test_bag_mcap"])
def test_rosbag2_malformed_frames_are_skipped_with_reasons(bag):
    frames, source = read_all(ROS2 / bag, topic="/test/sensor_msgs/image")
    assert frames == [] and source.partial is None
    assert source.skipped == {"data_size_mismatch": 2}  # rgb8 640x480 with 30 data bytes
    frames, source = read_all(ROS2 / bag, topic="/test/sensor_msgs/compressed_image")
    assert frames == [] and source.partial is None
    assert source.skipped == {"undecodable": 2}  # "jpeg" of 10 bytes
    assert source.frame_count == 2


def test_rosbag2_storage_files_read_directly():
    for storage in ("test_bag_sqlite3/test_bag_sqlite3.db3", "test_bag_mcap/test_bag_mcap.mcap"):
        frames, source = read_all(ROS2 / storage, topic="/test/sensor_msgs/image")
        assert source.recording == Path(storage).stem
        assert source.skipped == {"data_size_mismatch": 2}


def test_rosbag2_with_two_image_topics_and_94_in_all():
    with pytest.raises(RecordingError) as err:
        RosbagReader(RosbagParams()).open(ROS2 / "test_bag_mcap")
    assert "/test/sensor_msgs/compressed_image, /test/sensor_msgs/image" in str(err.value)


def test_recordings_of_folders_and_files():
    reader = RosbagReader()
    assert reader.recordings(ROS2) == [ROS2 / "test_bag_mcap", ROS2 / "test_bag_sqlite3"]
    assert reader.recordings(ROS2 / "test_bag_mcap") == [ROS2 / "test_bag_mcap"]
    assert reader.recordings(ROS1) == sorted(ROS1.glob("*.bag"))
    mcap_file = ROS2 / "test_bag_mcap" / "test_bag_mcap.mcap"
    assert reader.recordings(mcap_file) == [mcap_file]
    with pytest.raises(RecordingError, match="not a bag"):
        reader.recordings(DATA / "NOTICE")
