"""Bags written here with rosbags (ROS 1, ROS 2 sqlite3, ROS 2 MCAP) read back pixel for pixel,
and cut bags read up to the damage."""

import shutil
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

from fuzzyh_batch.errors import RecordingError
from fuzzyh_batch.readers.bagwriter import compressed_payload, image_payload, write_image_bag
from fuzzyh_batch.readers.normalize import NormalizeParams
from fuzzyh_batch.readers.rosbag import RosbagParams, RosbagReader

STORAGES = ["ros1", "sqlite3", "mcap"]
ENCODINGS = ["mono8", "8UC1", "mono16", "16UC1", "rgb8", "bgr8", "rgba8", "bgra8"]
START_NS = 1_700_000_000_000_000_000
PERIOD_NS = 16_666_667


def make_images(encoding: str, n: int = 3, h: int = 12, w: int = 16, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    sixteen = encoding in ("mono16", "16UC1")
    mono = encoding in ("mono8", "8UC1", "mono16", "16UC1")
    shape = (h, w) if mono else (h, w, 3)
    top = 65535 if sixteen else 255
    return [rng.integers(0, top, shape, endpoint=True).astype(np.uint16 if sixteen else np.uint8) for _ in range(n)]


def bag_path(tmp_path: Path, storage: str, name: str = "bag") -> Path:
    return tmp_path / (f"{name}.bag" if storage == "ros1" else name)


def read(path: Path, **params):
    with RosbagReader(RosbagParams(**params)).open(path) as source:
        return list(source), source


@pytest.mark.parametrize("storage", STORAGES)
@pytest.mark.parametrize("encoding", ENCODINGS)
def test_raw_encodings_round_trip(tmp_path, storage, encoding):
    images = make_images(encoding)
    path = write_image_bag(bag_path(tmp_path, storage), images, storage=storage, encoding=encoding)
    frames, source = read(path)
    assert source.partial is None and not source.skipped
    assert [f.index for f in frames] == [0, 1, 2]
    assert [f.timestamp_ns for f in frames] == [START_NS + i * PERIOD_NS for i in range(3)]
    for frame, image in zip(frames, images):
        assert frame.image.dtype == image.dtype
        np.testing.assert_array_equal(frame.image, image)  # mono as is, colour as BGR
        assert frame.raw is None


@pytest.mark.parametrize(
    "storage,options",
    [
        ("ros1", {"ros1_compression": "bz2"}),
        ("ros1", {"ros1_compression": "lz4", "ros1_chunk_bytes": 1000}),
        ("sqlite3", {"ros2_compression": "message"}),
        ("mcap", {"ros2_compression": "message"}),
        ("mcap", {"ros2_compression": "file"}),
    ],
)
def test_compressed_bags_round_trip(tmp_path, storage, options):
    images = make_images("mono16", n=4, h=24, w=32)
    path = write_image_bag(bag_path(tmp_path, storage), images, storage=storage, encoding="16UC1", **options)
    frames, source = read(path)
    assert source.partial is None and len(frames) == 4
    for frame, image in zip(frames, images):
        np.testing.assert_array_equal(frame.image, image)


@pytest.mark.parametrize("storage", STORAGES)
def test_big_endian_and_padded_rows(tmp_path, storage):
    images = make_images("mono16")
    path = write_image_bag(
        bag_path(tmp_path, storage), images, storage=storage, encoding="mono16", bigendian=True, row_padding=6
    )
    frames, source = read(path)
    assert not source.skipped
    for frame, image in zip(frames, images):
        assert frame.image.dtype.isnative
        np.testing.assert_array_equal(frame.image, image)
    images = make_images("rgb8")
    path = write_image_bag(bag_path(tmp_path, storage, "pad8"), images, storage=storage, encoding="rgb8", row_padding=5)
    frames, _ = read(path)
    for frame, image in zip(frames, images):
        np.testing.assert_array_equal(frame.image, image)


@pytest.mark.parametrize("storage", STORAGES)
@pytest.mark.parametrize("encoding", ["mono8", "16UC1", "bgr8", "rgb8"])
def test_png_compressed_round_trip_is_lossless(tmp_path, storage, encoding):
    images = make_images(encoding)
    path = write_image_bag(bag_path(tmp_path, storage), images, storage=storage, encoding=encoding, compressed="png")
    frames, source = read(path)
    assert not source.skipped and len(frames) == 3
    for frame, image in zip(frames, images):
        assert frame.image.dtype == image.dtype
        np.testing.assert_array_equal(frame.image, image)


@pytest.mark.parametrize("storage", STORAGES)
@pytest.mark.parametrize("encoding", ["mono8", "bgr8"])
def test_jpeg_compressed_round_trip(tmp_path, storage, encoding):
    # smooth images, so that JPEG error is small and a colour swap would show
    yy, xx = np.mgrid[0:48, 0:64]
    base = (xx * 3 + yy).astype(np.uint8)
    image = base if encoding == "mono8" else np.dstack([base, 255 - base, np.full_like(base, 40)])
    path = write_image_bag(bag_path(tmp_path, storage), [image], storage=storage, encoding=encoding, compressed="jpeg")
    frames, _ = read(path)
    assert frames[0].image.shape == image.shape
    assert np.abs(frames[0].image.astype(int) - image.astype(int)).mean() < 3.0


def test_compressed_format_strings_as_image_transport_writes_them():
    assert compressed_payload(np.zeros((4, 4), np.uint16), "16UC1", "png")["format"] == "16UC1; png compressed "
    assert compressed_payload(np.zeros((4, 4, 3), np.uint8), "rgb8", "jpeg")["format"] == "rgb8; jpeg compressed bgr8"


@pytest.mark.parametrize("storage", STORAGES)
def test_time_header_or_log(tmp_path, storage):
    images = make_images("mono8", n=2)
    offset = -5_000_000  # header stamps 5 ms before the recorder logged them
    path = write_image_bag(bag_path(tmp_path, storage), images, storage=storage, encoding="mono8", stamp_offset_ns=offset)
    header, _ = read(path)
    log, _ = read(path, time="log")
    assert [f.timestamp_ns for f in header] == [START_NS + offset, START_NS + PERIOD_NS + offset]
    assert [f.timestamp_ns for f in log] == [START_NS, START_NS + PERIOD_NS]


def test_start_stop_stride_select_source_frames(tmp_path):
    images = [np.full((4, 4), i, np.uint8) for i in range(10)]
    path = write_image_bag(tmp_path / "b.bag", images, storage="ros1", encoding="mono8")
    with RosbagReader(RosbagParams(start=2, stop=9, stride=3)).open(path) as source:
        assert source.frame_count == 3
        frames = list(source)
    assert [f.index for f in frames] == [2, 5, 8]
    assert [int(f.image[0, 0]) for f in frames] == [2, 5, 8]
    assert frames[0].timestamp_ns == START_NS + 2 * PERIOD_NS


def test_normalize_keeps_raw(tmp_path):
    images = [np.linspace(1000, 2000, 64, dtype=np.uint16).reshape(8, 8)]
    path = write_image_bag(tmp_path / "b", images, storage="mcap", encoding="mono16")
    frames, _ = read(path, normalize=NormalizeParams(agc="minmax"))
    frame = frames[0]
    assert frame.image.dtype == np.uint8 and frame.image.min() == 0 and frame.image.max() == 255
    np.testing.assert_array_equal(frame.raw, images[0])


def test_bad_frames_are_skipped_and_counted_and_the_rest_read(tmp_path):
    """A size mismatch, an unknown encoding and a corrupt PNG between good frames."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    good = make_images("mono8", n=2)
    path = tmp_path / "mixed"
    raw_type, comp_type = "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"

    def header(i):
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=i, nanosec=0), frame_id="c")

    with Ros2Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/cam", raw_type, typestore=store)
        short = image_payload(good[0], "mono8")
        short["data"] = short["data"][:-1]
        bad_enc = image_payload(good[0], "mono8") | {"encoding": "yuv422"}
        messages = [image_payload(good[0], "mono8"), short, bad_enc, image_payload(good[1], "mono8")]
        for i, fields in enumerate(messages):
            w.write(conn, i + 1, store.serialize_cdr(T[raw_type](header=header(i + 1), **fields), raw_type))
        conn2 = w.add_connection("/cam/compressed", comp_type, typestore=store)
        png = compressed_payload(good[0], "mono8", "png")
        broken = png | {"data": png["data"][: len(png["data"]) // 2]}
        for i, fields in enumerate([broken, png]):
            w.write(conn2, i + 1, store.serialize_cdr(T[comp_type](header=header(i + 1), **fields), comp_type))
    frames, source = read(path, topic="/cam")
    assert [f.index for f in frames] == [0, 3]
    np.testing.assert_array_equal(frames[1].image, good[1])
    assert source.skipped == {"data_size_mismatch": 1, "unsupported_encoding": 1}
    assert source.partial is None
    frames, source = read(path, topic="/cam/compressed")
    assert [f.index for f in frames] == [1] and source.skipped == {"undecodable": 1}


def cut_copy(path: Path, tmp_path: Path, fraction: float = 0.5) -> Path:
    """A copy of a bag with its (first) storage file cut at ``fraction`` of its size."""
    target = tmp_path / ("cut_" + path.name)
    if path.is_dir():
        shutil.copytree(path, target)
        storage = next(p for p in target.iterdir() if p.suffix in (".mcap", ".db3"))
    else:
        shutil.copyfile(path, target)
        storage = target
    with storage.open("r+b") as f:
        f.truncate(int(storage.stat().st_size * fraction))
    return target


@pytest.mark.parametrize(
    "storage,options",
    [
        ("ros1", {}),
        ("ros1", {"ros1_compression": "lz4"}),
        ("ros1", {"ros1_compression": "bz2", "ros1_chunk_bytes": 50_000}),
        ("sqlite3", {}),
        ("mcap", {}),
    ],
)
def test_cut_bag_reads_up_to_the_damage_and_is_partial(tmp_path, storage, options):
    images = make_images("mono16", n=20, h=96, w=128, seed=3)  # 24 kB frames: several lz4 blocks
    path = write_image_bag(bag_path(tmp_path, storage), images, storage=storage, encoding="mono16", **options)
    cut = cut_copy(path, tmp_path)
    with RosbagReader(RosbagParams()).open(cut) as source:
        frames = list(source)
    assert source.partial is not None and "\n" not in source.partial
    # the frames before the damage, in order, intact; none after it
    assert 3 <= len(frames) < 20
    assert [f.index for f in frames] == list(range(len(frames)))
    for frame in frames:
        np.testing.assert_array_equal(frame.image, images[frame.index])
        assert frame.timestamp_ns == START_NS + frame.index * PERIOD_NS


def test_cut_mcap_file_given_directly(tmp_path):
    images = make_images("mono8", n=10, h=32, w=32)
    path = write_image_bag(tmp_path / "b", images, storage="mcap", encoding="mono8")
    mcap = next(path.glob("*.mcap"))
    cut = cut_copy(mcap, tmp_path, 0.6)
    frames, source = read(cut)
    assert source.partial and 3 <= len(frames) < 10


def test_bag_cut_before_any_message_fails_clearly(tmp_path):
    path = write_image_bag(tmp_path / "b.bag", make_images("mono8"), storage="ros1", encoding="mono8")
    cut = tmp_path / "cut.bag"
    cut.write_bytes(path.read_bytes()[:4200])  # after the 4 kB bag header, inside the first chunk
    with pytest.raises(RecordingError, match="cannot open the bag.*nothing readable before the damage"):
        RosbagReader(RosbagParams()).open(cut)
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a bag at all")
    with pytest.raises(RecordingError, match="cannot open the bag"):
        RosbagReader(RosbagParams()).open(junk)


def test_bag_folder_gives_each_bag(tmp_path):
    for name, storage in [("a.bag", "ros1"), ("b", "sqlite3"), ("c10", "mcap"), ("c9", "mcap")]:
        write_image_bag(tmp_path / name, make_images("mono8", n=1), storage=storage, encoding="mono8")
    (tmp_path / "notes.txt").write_text("x")
    found = RosbagReader().recordings(tmp_path)
    assert [p.name for p in found] == ["a.bag", "b", "c9", "c10"]
    frames, _ = read(found[1])
    assert frames[0].recording == "b"


@pytest.mark.parametrize(
    "storage,options", [("ros1", {"ros1_compression": "lz4", "ros1_chunk_bytes": 50_000}), ("sqlite3", {})]
)
def test_bag_damaged_in_the_middle_with_its_index_intact(tmp_path, storage, options):
    """2 kB zeroed in the middle: rosbags opens the bag and fails on reaching the damage."""
    images = make_images("mono16", n=20, h=96, w=128, seed=4)
    path = write_image_bag(bag_path(tmp_path, storage), images, storage=storage, encoding="mono16", **options)
    storage_file = path if path.is_file() else next(path.glob("*.db3"))
    data = bytearray(storage_file.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 2000] = bytes(2000)
    storage_file.write_bytes(bytes(data))
    frames, source = read(path)
    assert source.partial is not None and source.partial.startswith("bag damaged")
    assert 3 <= len(frames) < 20
    assert [f.index for f in frames] == list(range(len(frames)))
    # frames in chunks before the damage are intact (ROS 1 has no checksum for a zeroed
    # payload inside the damaged chunk itself, so allow one)
    intact = sum(np.array_equal(f.image, images[f.index]) for f in frames)
    assert intact >= len(frames) - (1 if storage == "ros1" else 0)
