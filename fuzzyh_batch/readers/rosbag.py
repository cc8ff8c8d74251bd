"""The ``rosbag`` reader: image topics of ROS 1 bags and ROS 2 bags (sqlite3 and MCAP).

Built on rosbags' high-level ``AnyReader`` (every ROS 1 chunk compression, ROS 2 storages and
message compression). A bag rosbags cannot open because its end is missing (a cut ROS 1 bag
or MCAP file) is read in file order up to the damage (:mod:`.salvage`) and marked partial.
"""

from __future__ import annotations

import sqlite3
import struct
from pathlib import Path
from typing import Iterator, Literal

import yaml
from pydantic import Field
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag1 import ReaderError as Ros1ReaderError
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore

from fuzzyh_batch import yamlfile
from fuzzyh_batch.errors import RecordingError
from fuzzyh_batch.readers.common import FrameRangeParams, FrameSourceBase, natural_key, recording_id
from fuzzyh_batch.readers.ros_images import (
    IMAGE_TYPES,
    SKIP_UNDESERIALISABLE,
    BadFrame,
    decode_message,
    stamp_ns,
)
from fuzzyh_batch.readers.salvage import Damage, DamagedBag, DamagedSqlite, ZstdError, open_damaged
from fuzzyh_batch.types import Frame

try:  # rosbags reads sqlite3 storage through apsw when it is installed
    from apsw import Error as _ApswError
except ImportError:  # pragma: no cover - depends on the rosbags version
    _ApswError = sqlite3.DatabaseError

BAG_SUFFIXES = (".bag", ".mcap", ".db3")
_READ_ERRORS = (
    AnyReaderError,
    Ros1ReaderError,
    Ros2ReaderError,
    sqlite3.DatabaseError,
    _ApswError,
    struct.error,
    EOFError,
    OSError,
)


class RosbagParams(FrameRangeParams):
    topic: str | None = Field(
        None,
        description="image topic to read (sensor_msgs/Image or CompressedImage); null: the bag's only image topic",
    )
    time: Literal["header", "log"] = Field(
        "header",
        description="frame time: header (the message's header stamp; the log time where the stamp is 0) "
        "or log (when the recorder received it), in ns",
    )


class RosbagReader:
    """Reads one image topic of ROS 1 and ROS 2 bags as frames."""

    def __init__(self, params: RosbagParams | None = None):
        self.params = params or RosbagParams()

    def recordings(self, path: Path) -> list[Path]:
        """A bag file (.bag, .mcap, .db3) or ROS 2 bag folder (with metadata.yaml) is one
        recording; another folder gives every bag directly inside it, in natural order."""
        path = Path(path)
        if _is_bag(path):
            return [path]
        if path.is_dir():
            return sorted((p for p in path.iterdir() if _is_bag(p)), key=natural_key)
        if path.is_file():
            raise RecordingError(f"{path}: not a bag (expected .bag, .mcap, .db3 or a ROS 2 bag folder)")
        raise RecordingError(f"{path}: no such file or folder")

    def open(self, path: Path) -> "RosbagSource":
        return RosbagSource(Path(path), self.params)


def _is_bag(path: Path) -> bool:
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.is_file() and path.suffix.lower() in BAG_SUFFIXES


class RosbagSource(FrameSourceBase):
    """One opened bag; iterating yields the frames of its image topic."""

    def __init__(self, path: Path, params: RosbagParams):
        super().__init__(recording_id(path), params)
        self.path = path
        self.params: RosbagParams = params
        self._reader: AnyReader | None = None
        self._damaged: list[DamagedBag | DamagedSqlite] = []
        self._count: int | None = None
        try:
            reader = AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
            reader.open()
        except (*_READ_ERRORS, SerdeError) as err:
            self._open_damaged(err)
        else:
            self._reader = reader
            try:
                found = {name: info.msgtype or "" for name, info in reader.topics.items()}
                self.topic = self._choose_topic(found)
                self._connections = [c for c in reader.connections if c.topic == self.topic]
                self._count = params.count(sum(c.msgcount for c in self._connections))
            except BaseException:
                self.close()
                raise

    @property
    def frame_count(self) -> int | None:
        return self._count

    # -- opening ------------------------------------------------------------------------

    def _open_damaged(self, err: Exception) -> None:
        for file in _storage_files(self.path):
            try:
                self._damaged.append(open_damaged(file))
            except Damage:
                break  # later files are of no use without this one
        if not self._damaged:
            raise RecordingError(f"{self.path}: cannot open the bag: {_one_line(err)}") from None
        found: dict[str, str] = {}
        for bag in self._damaged:
            for topic, msgtype in bag.topics().items():
                found.setdefault(topic, msgtype)
        if not found:
            damage = next((b.damage for b in self._damaged if b.damage), "no records")
            self._close()
            raise RecordingError(
                f"{self.path}: cannot open the bag ({_one_line(err)}), and nothing readable "
                f"before the damage ({damage})"
            )
        try:
            self.topic = self._choose_topic(found)
        except BaseException:
            self._close()
            raise
        self.partial = f"bag not readable as a whole ({_one_line(err)}); read in file order up to the damage"

    def _choose_topic(self, found: dict[str, str]) -> str:
        images = sorted(t for t, typ in found.items() if typ in IMAGE_TYPES)
        listing = ", ".join(f"{t} ({typ})" for t, typ in sorted(found.items())) or "none"
        wanted = self.params.topic
        if wanted is not None:
            if wanted in images:
                return wanted
            if wanted in found:
                raise RecordingError(
                    f"{self.path}: topic: {wanted!r} is {found[wanted]}, not an image topic; "
                    f"image topics: {', '.join(images) or 'none'}"
                )
            raise RecordingError(
                f"{self.path}: topic: {wanted!r} is not in the bag; "
                f"image topics: {', '.join(images) or 'none'}; all topics: {listing}"
            )
        if len(images) == 1:
            return images[0]
        if not images:
            raise RecordingError(
                f"{self.path}: no image topic (sensor_msgs/Image or CompressedImage); "
                f"the bag has: {listing}"
            )
        raise RecordingError(
            f"{self.path}: several image topics, set topic: to one of {', '.join(images)}"
        )

    # -- reading ------------------------------------------------------------------------

    def _frames(self) -> Iterator[Frame]:
        if self._reader is not None:
            yield from self._frames_from(self._indexed_messages())
            return
        yield from self._frames_from(self._damaged_messages())

    def _damaged_messages(self):
        for bag in self._damaged:
            for m in bag.messages(self.topic):
                yield m.log_time_ns, m.data, m.msgtype, bag.deserialize
            if bag.damage is not None:
                self.partial = f"{bag.path.name}: {bag.damage}; frames before it were read"
                return

    def _indexed_messages(self):
        reader = self._reader
        deserialize = reader.deserialize
        try:
            for connection, log_time, raw in reader.messages(self._connections):
                yield log_time, raw, connection.msgtype, deserialize
        except (*_READ_ERRORS, RuntimeError, ValueError, ZstdError) as err:  # lz4 raises RuntimeError
            self.partial = f"bag damaged: {_one_line(err)}; frames before it were read"

    def _frames_from(self, messages) -> Iterator[Frame]:
        params = self.params
        use_header = params.time == "header"
        recording = self.recording
        skip = self.skipped
        index = -1
        for log_time, raw, msgtype, deserialize in messages:
            index += 1
            if params.done(index):
                break
            if not params.selects(index):
                continue
            try:
                msg = deserialize(raw, msgtype)
            except (AnyReaderError, SerdeError, struct.error, ValueError, IndexError, KeyError):
                skip[SKIP_UNDESERIALISABLE] += 1
                continue
            try:
                image = decode_message(msg, msgtype)
            except BadFrame as bad:
                skip[bad.reason] += 1
                continue
            stamp = stamp_ns(msg) if use_header else 0
            yield Frame(recording, index, stamp or log_time, image)

    def _close(self) -> None:
        if self._reader is not None:
            reader, self._reader = self._reader, None
            reader.close()
        for bag in self._damaged:
            bag.close()
        self._damaged = []


def _storage_files(path: Path) -> list[Path]:
    """The files of a bag that rosbags could not open: the bag itself, or the storage files
    a ROS 2 folder lists (all .mcap files in it when metadata.yaml is unreadable)."""
    if path.is_file():
        return [path]
    try:
        meta = yamlfile.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        files = [path / Path(p).name for p in meta["relative_file_paths"]]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        files = sorted((*path.glob("*.mcap"), *path.glob("*.db3")), key=natural_key)
    return [f for f in files if f.is_file() and f.suffix in (".mcap", ".db3", ".bag")]


def _one_line(err: Exception) -> str:
    text = " ".join(str(err).split())
    return text or type(err).__name__
