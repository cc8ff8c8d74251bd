"""Reading what is left of a damaged bag: records in file order, up to the damage.

rosbags (like ROS itself) needs a bag's index, written at its END: a ROS 1 bag or an MCAP file
cut short (a recorder killed, a disk full, a copy interrupted) has none, and rosbags refuses
it. These scanners walk the records from the start instead and stop at the first record that
is incomplete or malformed. A chunk cut in the middle still gives its complete messages when
it is uncompressed or lz4 (stream-decompressed); a cut bz2/zstd chunk is lost as a whole.

A cut sqlite3 file has a header promising pages that are not there, and SQLite refuses it as
"malformed". A temporary copy with the header's page count marked stale makes SQLite size the
database from the file instead; the messages are then read in insertion order until the first
missing page.

Message bytes are deserialised with rosbags' built-in type store (the image messages are
standard types).
"""

from __future__ import annotations

import bz2
import io
import os
import shutil
import sqlite3
import struct
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Callable, Iterator

import lz4.frame
from rosbags.rosbag1.reader import Header as Ros1Header
from rosbags.rosbag1.reader import ReaderError as Ros1ReaderError
from rosbags.rosbag1.reader import RecordType as Ros1Record
from rosbags.rosbag1.reader import read_uint32
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.msg import normalize_msgtype

try:  # Python >= 3.14
    from compression import zstd  # type: ignore[import-not-found]
except ImportError:  # pragma: no cover - depends on the Python version
    from backports import zstd  # type: ignore[no-redef]

ZstdError = zstd.ZstdError

MCAP_MAGIC = b"\x89MCAP0\r\n"


class Damage(Exception):
    """The file ends or breaks here; ``str(self)`` says how."""


@dataclass
class Message:
    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes | memoryview


def open_damaged(path: Path) -> "DamagedBag | DamagedSqlite":
    """The salvage reader for one storage file (raises :class:`Damage` if it has none)."""
    if path.suffix == ".db3":
        return DamagedSqlite(path)
    return DamagedBag(path)


class DamagedBag:
    """A ROS 1 bag or MCAP file read in file order, without its index.

    Iterate :meth:`messages`; afterwards :attr:`damage` says why reading stopped (None if the
    file ended cleanly, which for these formats still means its index was missing).
    """

    def __init__(self, path: Path):
        self.path = path
        with path.open("rb") as f:
            head = f.read(13)
        if head.startswith(b"#ROSBAG V2.0\n"):
            self.kind = "ros1"
            self.typestore = get_typestore(Stores.ROS1_NOETIC)
        elif head.startswith(MCAP_MAGIC):
            self.kind = "mcap"
            self.typestore = get_typestore(Stores.LATEST)
        else:
            raise Damage("neither a ROS 1 bag nor an MCAP file (bad magic)")
        self.damage: str | None = None

    def deserialize(self, data, msgtype: str):
        if self.kind == "ros1":
            return self.typestore.deserialize_ros1(data, msgtype)
        return self.typestore.deserialize_cdr(data, msgtype)

    def topics(self) -> dict[str, str]:
        """Topic -> message type of every connection/channel seen before the damage."""
        found: dict[str, str] = {}
        for _ in self._scan(found, want=None):
            pass
        return found

    def messages(self, topic: str) -> Iterator[Message]:
        """The messages of one topic in file order, up to the damage."""
        self.damage = None
        yield from self._scan({}, want=topic)

    def _scan(self, topics: dict[str, str], want: str | None) -> Iterator[Message]:
        scan = _scan_ros1 if self.kind == "ros1" else _scan_mcap
        with self.path.open("rb") as f:
            try:
                yield from scan(f, topics, want)
            except Damage as err:
                self.damage = str(err)
            except (Ros1ReaderError, struct.error, ValueError, EOFError, OSError) as err:
                self.damage = f"malformed record at byte {f.tell()}: {err}"

    def close(self) -> None:
        pass


class DamagedSqlite:
    """A cut ROS 2 sqlite3 storage file, read from a repaired temporary copy."""

    def __init__(self, path: Path):
        self.path = path
        self.damage: str | None = None
        self.typestore = get_typestore(Stores.LATEST)
        self._tmp = tempfile.TemporaryDirectory(prefix="fuzzyh-salvage-")
        copy = Path(self._tmp.name) / path.name
        try:
            shutil.copyfile(path, copy)
            with copy.open("r+b") as f:
                header = f.read(100)
                if not header.startswith(b"SQLite format 3\x00") or len(header) < 100:
                    raise Damage("not an SQLite database (bad header)")
                # the page count at offset 28 is trusted only while the "version valid for"
                # number at 92 equals the change counter at 24: make them differ
                (counter,) = struct.unpack_from(">I", header, 24)
                f.seek(92)
                f.write(struct.pack(">I", (counter + 1) & 0xFFFFFFFF))
            self._db = sqlite3.connect(f"file:{copy}?mode=ro", uri=True)
            self._topics = {name: msgtype for name, msgtype in self._db.execute("SELECT name, type FROM topics")}
        except (OSError, sqlite3.DatabaseError) as err:
            self._tmp.cleanup()
            raise Damage(f"sqlite3 storage unreadable: {err}") from None
        except BaseException:
            self._tmp.cleanup()
            raise

    def deserialize(self, data, msgtype: str):
        return self.typestore.deserialize_cdr(data, msgtype)

    def topics(self) -> dict[str, str]:
        return dict(self._topics)

    def messages(self, topic: str) -> Iterator[Message]:
        self.damage = None
        msgtype = self._topics.get(topic, "")
        query = (
            "SELECT messages.timestamp, messages.data FROM messages JOIN topics ON messages.topic_id = topics.id "
            "WHERE topics.name = ? ORDER BY messages.id"
        )
        try:
            for timestamp, data in self._db.execute(query, (topic,)):
                yield Message(topic, msgtype, int(timestamp), data)
        except sqlite3.DatabaseError as err:
            self.damage = f"sqlite3 storage damaged: {err}"

    def close(self) -> None:
        self._db.close()
        self._tmp.cleanup()


# --- ROS 1 -------------------------------------------------------------------------------

def _partial_decompressor(name: str) -> Callable[[bytes], bytes]:
    """Decompress as much of a (possibly cut) buffer as its format allows."""
    if name in ("none", ""):
        return lambda data: data
    if name == "lz4":
        return lambda data: lz4.frame.LZ4FrameDecompressor().decompress(data)
    if name == "bz2":
        return lambda data: bz2.BZ2Decompressor().decompress(data)
    if name == "zstd":
        return lambda data: zstd.ZstdDecompressor().decompress(data)
    raise Damage(f"unsupported chunk compression {name!r}")


def _scan_ros1(f: BinaryIO, topics: dict[str, str], want: str | None) -> Iterator[Message]:
    file_size = os.fstat(f.fileno()).st_size
    f.readline()  # magic
    Ros1Header.read(f, Ros1Record.BAGHEADER)
    f.seek(read_uint32(f), io.SEEK_CUR)
    conns: dict[int, tuple[str, str]] = {}
    while True:
        pos = f.tell()
        if not f.read(1):
            return  # clean end of file (but no index)
        f.seek(pos)
        try:
            header = Ros1Header.read(f)
        except Ros1ReaderError as err:
            raise Damage(f"record header cut at byte {pos}") from err
        op = header.get_uint8("op")
        size = read_uint32(f)
        if op == Ros1Record.CHUNK:
            payload = f.read(size)
            decompress = _partial_decompressor(header.get_string("compression"))
            cut = len(payload) < size
            try:
                records = decompress(payload)
            except Exception as err:  # noqa: BLE001 - any codec error means damage here
                raise Damage(f"chunk at byte {pos} does not decompress: {err}") from err
            yield from _ros1_records(io.BytesIO(records), conns, topics, want, pos, tolerant=cut)
            if cut:
                raise Damage(f"file cut inside the chunk at byte {pos}")
        elif op in (Ros1Record.CONNECTION, Ros1Record.MSGDATA):
            record = f.read(size)
            if len(record) < size:
                raise Damage(f"file cut inside the record at byte {pos}")
            yield from _ros1_record(header, op, record, conns, topics, want)
        else:  # index data, chunk info: not needed in file order
            if f.tell() + size > file_size:
                raise Damage(f"file cut inside the record at byte {pos}")
            f.seek(size, io.SEEK_CUR)


def _ros1_records(bio, conns, topics, want, chunk_pos: int, tolerant: bool) -> Iterator[Message]:
    end = len(bio.getbuffer())
    while bio.tell() < end:
        try:
            header = Ros1Header.read(bio)
            op = header.get_uint8("op")
            size = read_uint32(bio)
            record = bio.read(size)
            if len(record) < size:
                raise Ros1ReaderError("record cut")
        except Ros1ReaderError as err:
            if tolerant:
                return  # the rest of this chunk was lost with the end of the file
            raise Damage(f"malformed record in the chunk at byte {chunk_pos}") from err
        yield from _ros1_record(header, op, record, conns, topics, want)


def _ros1_record(header, op, record, conns, topics, want) -> Iterator[Message]:
    if op == Ros1Record.CONNECTION:
        conn_header = Ros1Header.read(io.BytesIO(struct.pack("<I", len(record)) + record))
        topic = header.get_string("topic")
        msgtype = normalize_msgtype(conn_header.get_string("type"))
        conns[header.get_uint32("conn")] = (topic, msgtype)
        topics.setdefault(topic, msgtype)
    elif op == Ros1Record.MSGDATA and want is not None:
        topic, msgtype = conns.get(header.get_uint32("conn"), ("", ""))
        if topic == want:
            yield Message(topic, msgtype, header.get_time("time"), record)


# --- MCAP --------------------------------------------------------------------------------

_OP_CHANNEL, _OP_SCHEMA, _OP_MESSAGE, _OP_CHUNK, _OP_FOOTER, _OP_DATA_END = 0x04, 0x03, 0x05, 0x06, 0x02, 0x0F


def _mcap_string(buf: memoryview, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    return bytes(buf[pos + 4 : pos + 4 + n]).decode(), pos + 4 + n


def _scan_mcap(f: BinaryIO, topics: dict[str, str], want: str | None) -> Iterator[Message]:
    f.read(len(MCAP_MAGIC))
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    while True:
        pos = f.tell()
        head = f.read(9)
        if not head:
            return
        if len(head) < 9:
            raise Damage(f"record header cut at byte {pos}")
        op, size = head[0], struct.unpack_from("<Q", head, 1)[0]
        if op in (_OP_FOOTER, _OP_DATA_END):
            return  # the data section ended cleanly (only the summary is missing)
        if op == _OP_CHUNK:
            record = f.read(size)
            cut = len(record) < size
            yield from _mcap_chunk(memoryview(record), schemas, channels, topics, want, pos, cut)
            if cut:
                raise Damage(f"file cut inside the chunk at byte {pos}")
            continue
        if op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
            record = f.read(size)
            if len(record) < size:
                raise Damage(f"file cut inside the record at byte {pos}")
            yield from _mcap_record(op, memoryview(record), schemas, channels, topics, want)
        else:
            f.seek(size, io.SEEK_CUR)


def _mcap_chunk(rec: memoryview, schemas, channels, topics, want, pos: int, cut: bool) -> Iterator[Message]:
    if len(rec) < 28:
        return
    compression, at = _mcap_string(rec, 28)
    (length,) = struct.unpack_from("<Q", rec, at)
    payload = bytes(rec[at + 8 : at + 8 + length])
    try:
        records = memoryview(_partial_decompressor(compression or "none")(payload))
    except Exception as err:  # noqa: BLE001 - any codec error means damage here
        raise Damage(f"chunk at byte {pos} does not decompress: {err}") from err
    at = 0
    while at + 9 <= len(records):
        op, size = records[at], struct.unpack_from("<Q", records, at + 1)[0]
        body = records[at + 9 : at + 9 + size]
        if len(body) < size:
            if cut:
                return
            raise Damage(f"malformed record in the chunk at byte {pos}")
        yield from _mcap_record(op, body, schemas, channels, topics, want)
        at += 9 + size


def _mcap_record(op: int, rec: memoryview, schemas, channels, topics, want) -> Iterator[Message]:
    if op == _OP_SCHEMA:
        (sid,) = struct.unpack_from("<H", rec, 0)
        schemas[sid], _ = _mcap_string(rec, 2)
    elif op == _OP_CHANNEL:
        cid, sid = struct.unpack_from("<HH", rec, 0)
        topic, _ = _mcap_string(rec, 4)
        msgtype = schemas.get(sid, "")
        channels[cid] = (topic, msgtype)
        topics.setdefault(topic, msgtype)
    elif op == _OP_MESSAGE and want is not None:
        (cid,) = struct.unpack_from("<H", rec, 0)
        topic, msgtype = channels.get(cid, ("", ""))
        if topic == want:
            (log_time,) = struct.unpack_from("<Q", rec, 6)
            yield Message(topic, msgtype, log_time, rec[22:])
