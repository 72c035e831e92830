"""Opening any ROS bag as a stream of deserialized messages, damaged ones included.

:func:`open_bag` reads ROS 1 ``.bag`` files, rosbag2 directories (MCAP or sqlite3 storage) and bare
``.mcap`` files through ``rosbags.highlevel.AnyReader``. An ``.mcap`` whose writer was killed (no
footer, often no metadata.yaml) is read up to its last complete chunk by :class:`SalvagedMcap`.
A truncated or corrupt bag raises :class:`SourceError` naming the tool that repairs it.
"""

from __future__ import annotations

import dataclasses
import logging
import struct
import sys
from collections.abc import Collection, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import Any, Protocol

import lz4.frame
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, McapRecord, Message, Schema
from mcap.stream_reader import breakup_chunk
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag1 import ReaderError as Ros1ReaderError
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from flint.core.errors import SourceError

if sys.version_info >= (3, 14):
    from compression import zstd
else:
    from backports import zstd

log = logging.getLogger(__name__)

_READER_ERRORS = (AnyReaderError, Ros1ReaderError, Ros2ReaderError, struct.error)
_MCAP_ERRORS = (McapError, struct.error, ValueError, RuntimeError, zstd.ZstdError)
_MCAP_MAGIC = b"\x89MCAP0\r\n"
_REPAIR_HINTS = {
    ".bag": "if it was not closed cleanly, run `rosbag reindex {path}` (ROS 1); else re-copy it",
    ".mcap": "recover it with `mcap recover {path} -o recovered.mcap` or re-copy it",
    ".db3": "re-copy it, or try `sqlite3 {path} .recover` on a copy",
}


class BagLog(Protocol):
    """Messages of one bag: topic types and deserialized messages in time order."""

    topics: dict[str, str]
    """Message type of every topic, e.g. ``{"/odom": "nav_msgs/msg/Odometry"}``."""

    def messages(self, topics: Collection[str]) -> Iterator[tuple[str, int, Any]]:
        """(topic, log time in ns, message or :class:`Undecodable`) of ``topics``."""
        ...


class _ReaderLog:
    """A bag opened with rosbags' AnyReader."""

    def __init__(self, reader: AnyReader, path: Path) -> None:
        self.reader = reader
        self.path = path
        self.topics = {c.topic: c.msgtype for c in reader.connections}

    def count(self, topic: str) -> int:
        """Messages on ``topic``, from the bag's index (nothing is read)."""
        return sum(int(c.msgcount) for c in self.reader.connections if c.topic == topic)

    def messages(self, topics: Collection[str]) -> Iterator[tuple[str, int, Any]]:
        conns = [c for c in self.reader.connections if c.topic in topics]
        if not conns:
            return
        try:
            for conn, stamp, raw in self.reader.messages(connections=conns):
                yield conn.topic, stamp, self._deserialize(raw, conn.msgtype)
        except _READER_ERRORS as exc:
            raise SourceError(_damaged(self.path, exc)) from exc

    def _deserialize(self, raw: bytes, msgtype: str) -> Any:
        try:
            return self.reader.deserialize(raw, msgtype)
        except AnyReaderError as exc:
            return Undecodable(str(exc))


@dataclass
class Undecodable:
    """Stands in for a message whose bytes do not deserialize."""

    error: str


def _damaged(path: Path, exc: BaseException) -> str:
    files = (
        sorted(p for p in path.iterdir() if p.suffix in _REPAIR_HINTS) if path.is_dir() else [path]
    )
    what = f"{path} ({', '.join(p.name for p in files)})" if path.is_dir() else str(path)
    hints = {_REPAIR_HINTS[p.suffix].format(path=p) for p in files}
    return f"bag {what} is truncated or corrupt ({exc}); {'; '.join(hints) or 're-copy it'}"


def has_footer(path: Path) -> bool:
    """Whether an .mcap ends with its closing magic; a killed writer leaves none."""
    with path.open("rb") as f:
        if f.seek(0, 2) < 2 * len(_MCAP_MAGIC):
            return False
        f.seek(-len(_MCAP_MAGIC), 2)
        return f.read() == _MCAP_MAGIC


def _decompressed(chunk: Chunk) -> Chunk:
    if chunk.compression == "zstd":
        return dataclasses.replace(chunk, compression="", data=zstd.decompress(chunk.data))
    if chunk.compression == "lz4":
        return dataclasses.replace(chunk, compression="", data=lz4.frame.decompress(chunk.data))
    return chunk


def _parse_record(opcode: int, body: bytes) -> list[McapRecord]:
    stream = ReadDataStream(BytesIO(body))
    if opcode == Opcode.CHUNK:
        return breakup_chunk(_decompressed(Chunk.read(stream)))
    if opcode == Opcode.SCHEMA:
        return [Schema.read(stream)]
    if opcode == Opcode.CHANNEL:
        return [Channel.read(stream)]
    if opcode == Opcode.MESSAGE:
        return [Message.read(stream, len(body))]
    return []


def _schema_typestore(schemas: Iterable[Schema]) -> Typestore:
    """A typestore of the message definitions an MCAP file carries in its schemas."""
    sep = "=" * 80 + "\n"
    typs: dict[str, Any] = {}
    for schema in schemas:
        text = schema.data.decode()
        if schema.encoding == "ros2msg":
            typs.update(get_types_from_msg(text, schema.name))
        elif schema.encoding == "ros2idl":
            parts = [p.split("\n", 1)[1] for p in text.split(sep)[1:]] or [text]
            for idl in parts:
                typs.update(get_types_from_idl(idl))
    typestore = get_typestore(Stores.EMPTY)
    typestore.register(typs)
    return typestore


class SalvagedMcap:
    """The complete records of an unfinished MCAP file (its writer was killed), in file order.

    Each record's length is checked against the file size, so the record the kill cut short ends
    the scan; records are parsed and chunks split by the ``mcap`` package.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._end = path.stat().st_size
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        for record in self._records():
            if isinstance(record, Schema):
                self.schemas[record.id] = record
            elif isinstance(record, Channel):
                self.channels[record.id] = record
        if not self.channels:
            raise SourceError(_damaged(path, ValueError("no complete MCAP chunk before the cut")))
        self.topics = {
            c.topic: self.schemas[c.schema_id].name
            for c in self.channels.values()
            if c.schema_id in self.schemas
        }
        self.typestore = _schema_typestore(self.schemas.values())

    def _records(self) -> Iterator[McapRecord]:
        """Records up to the first incomplete one (the cut) or damaged one (warned about once)."""
        with self.path.open("rb") as f:
            if f.read(len(_MCAP_MAGIC)) != _MCAP_MAGIC:
                raise SourceError(_damaged(self.path, ValueError("invalid MCAP magic")))
            while f.tell() < self._end and len(head := f.read(9)) == 9:
                start = f.tell() - 9
                opcode, length = struct.unpack("<BQ", head)
                if f.tell() + length > self._end or opcode == Opcode.FOOTER:
                    return
                try:
                    records = _parse_record(opcode, f.read(length))
                except _MCAP_ERRORS as exc:
                    log.warning(
                        "%s: stopping at a damaged record at byte %d: %s", self.path, start, exc
                    )
                    self._end = start
                    return
                yield from records

    def messages(self, topics: Collection[str]) -> Iterator[tuple[str, int, Any]]:
        wanted = {cid: c for cid, c in self.channels.items() if c.topic in topics}
        for record in self._records():
            if isinstance(record, Message) and record.channel_id in wanted:
                topic = wanted[record.channel_id].topic
                yield topic, record.log_time, self._deserialize(record.data, self.topics[topic])

    def _deserialize(self, data: bytes, msgtype: str) -> Any:
        try:
            return self.typestore.deserialize_cdr(data, msgtype)
        except (SerdeError, KeyError, struct.error, ValueError) as exc:
            return Undecodable(f"{msgtype}: {exc}")


def _storage_file(path: Path) -> Path:
    """What to open for ``path``: a bag file, a rosbag2 directory, or the lone file of a directory
    whose metadata.yaml is missing (its recorder was killed)."""
    if path.is_file():
        if path.suffix not in _REPAIR_HINTS:
            raise SourceError(f"{path} is not a ROS bag: expected a .bag, .mcap or .db3 file")
        return path
    files = sorted(p for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
    if (path / "metadata.yaml").exists():
        mcaps = [p for p in files if p.suffix == ".mcap"]
        return mcaps[0] if len(mcaps) == 1 and not has_footer(mcaps[0]) else path
    if len(files) != 1:
        found = ", ".join(p.name for p in files) or "none"
        raise SourceError(
            f"{path} has no metadata.yaml and not exactly one .mcap/.db3 file (found: {found}); "
            "pass one storage file as source.path"
        )
    return files[0]


def bag_storage(path: Path) -> Path:
    """What :func:`open_bag` opens for ``path`` (the path, or its lone storage file), after the
    checks that need no reading of it; SourceError says what is wrong and what to do."""
    if not path.exists():
        raise SourceError(f"bag {path} does not exist; check source.path")
    target = _storage_file(path)
    if target.is_file() and target.stat().st_size == 0:
        raise SourceError(
            f"bag {target} is empty (0 bytes): nothing was recorded into it (or the copy failed); "
            "record or copy it again"
        )
    return target


def is_salvaged(target: Path) -> bool:
    """Whether :func:`open_bag` reads ``target`` (from :func:`bag_storage`) by scanning its
    chunks, an MCAP file whose writer was interrupted before the footer."""
    return target.suffix == ".mcap" and not has_footer(target)


@contextmanager
def open_bag(path: Path) -> Iterator[BagLog]:
    """Open any supported bag for reading; SourceError says what is wrong and what to do."""
    target = bag_storage(path)
    if is_salvaged(target):
        log.warning(
            "%s has no MCAP footer (its writer was interrupted); reading its complete chunks",
            target,
        )
        yield SalvagedMcap(target)
        return
    try:
        reader = AnyReader([target])
        reader.open()
    except _READER_ERRORS as exc:
        raise SourceError(_damaged(target, exc)) from exc
    try:
        yield _ReaderLog(reader, target)
    finally:
        reader.close()
