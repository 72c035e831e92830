"""Writing ROS bags: rosbag2 (MCAP or sqlite3) directories and ROS 1 ``.bag`` files.

One writer for every FLINT output that ends up in a bag (the costmap sink, test fixtures, the
simulator recorder). Connections are created on the first message of a topic, from the message's
``__msgtype__``, and messages are serialized with the writer's typestore (CDR for rosbag2, ROS 1
serialization for ``.bag``).

Crash safety (MCAP): rosbags' MCAP writer keeps the open chunk in memory (up to 1 MiB), writes
schemas and channels inside chunks, and writes the summary, footer and ``metadata.yaml`` only on
close. A killed process therefore leaves an ``.mcap`` without footer and no ``metadata.yaml``. This
writer closes chunks at ``chunk_bytes`` or ``flush_interval_s`` and hands each one to the operating
system at once, so everything up to the last completed chunk survives a kill; ``BagSource`` reads
such an unfinished ``.mcap`` (``flint.io.bag_source``). rosbag2 sqlite3 commits only on close and
ROS 1 bags need ``rosbag reindex`` after a crash.

A write the operating system refuses (a full disk) raises :class:`~flint.core.errors.OutputError`;
closing the writer then keeps the chunks already on disk and still writes ``metadata.yaml`` where
there is room for it, so the bag reads up to its last complete chunk.
"""

from __future__ import annotations

import contextlib
import functools
import shutil
import struct
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol

from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Rosbag2Writer
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from flint.core.errors import ConfigError, FlintError, OutputError
from flint.io.outputs import output_error
from flint.io.ros_convert import Transform, tf_message
from flint.io.ros_topics import jazzy_typestore

#: QoS that ``ros2 bag play`` needs to latch a topic such as /tf_static (transient local).
LATCHED_QOS = Qos(
    history=QosHistory.KEEP_LAST,
    depth=1,
    reliability=QosReliability.RELIABLE,
    durability=QosDurability.TRANSIENT_LOCAL,
    deadline=QosTime(0, 0),
    lifespan=QosTime(0, 0),
    liveliness=QosLiveliness.AUTOMATIC,
    liveliness_lease_duration=QosTime(0, 0),
    avoid_ros_namespace_conventions=False,
)
_BAG_SUFFIXES = (".bag", ".mcap", ".db3")
_BAG_DIR_ENTRIES = (".mcap", ".db3", ".db3-shm", ".db3-wal", ".yaml")


class BagWriterError(FlintError):
    """A message could not be written (wrong typestore, writer not open)."""


class _Backend(Protocol):
    """What BagWriter needs from one bag format."""

    def open(self) -> None: ...
    def compress(self) -> None: ...
    def connect(self, topic: str, msgtype: str, latched: bool) -> Connection: ...
    def serialize(self, msg: Any, msgtype: str) -> memoryview: ...
    def write(self, connection: Connection, stamp_ns: int, data: memoryview) -> None: ...
    def pending(self) -> int: ...
    def flush(self) -> None: ...
    def close(self) -> None: ...
    def close_unfinished(self) -> None: ...


class _UnfinishedMcap:
    """Stands in for rosbags' MCAP storage once a write failed: closing it only releases the
    file (the footer cannot go where the chunks could not), so the writer still writes
    metadata.yaml next to an unfinished .mcap, which FLINT's reader salvages."""

    def __init__(self, storage: Any) -> None:
        self.storage = storage
        self.path = storage.path

    def close(self, version: int, metadata: str) -> None:
        # its buffer holds the data the failed write already reported lost
        with contextlib.suppress(OSError):
            self.storage.bio.close()


class _Rosbag2Backend:
    """rosbags' rosbag2 writer, with MCAP chunks bounded and flushed for crash safety."""

    def __init__(self, path: Path, storage: StoragePlugin, typestore: Typestore, chunk_bytes: int):
        self.bag = Rosbag2Writer(path, version=Rosbag2Writer.VERSION_LATEST, storage_plugin=storage)
        self.storage = storage
        self.typestore = typestore
        self.chunk_bytes = chunk_bytes
        self._chunks = 0
        self._written = 0

    def open(self) -> None:
        self.bag.open()

    def compress(self) -> None:
        """zstd: MCAP chunk compression (ros2 bag and Foxglove read it), per message for sqlite3."""
        mode = CompressionMode.STORAGE
        if self.storage == StoragePlugin.SQLITE3:
            mode = CompressionMode.MESSAGE
        self.bag.set_compression(mode, CompressionFormat.ZSTD)

    def connect(self, topic: str, msgtype: str, latched: bool) -> Connection:
        qos = [LATCHED_QOS] if latched else []
        return self.bag.add_connection(
            topic, msgtype, typestore=self.typestore, offered_qos_profiles=qos
        )

    def serialize(self, msg: Any, msgtype: str) -> memoryview:
        return self.typestore.serialize_cdr(msg, msgtype)

    def _mcap(self) -> McapWriter | None:
        storage = self.bag.storage
        return storage if isinstance(storage, McapWriter) else None

    def write(self, connection: Connection, stamp_ns: int, data: memoryview) -> None:
        self.bag.write(connection, stamp_ns, data)
        self._written += 1
        mcap = self._mcap()
        if mcap is None:
            return
        if len(mcap.chunks) != self._chunks:  # rosbags closed a full (1 MiB) chunk itself
            self._chunks = len(mcap.chunks)
            mcap.bio.flush()
        if mcap.chunk.bio.tell() >= self.chunk_bytes:
            self.flush()

    def pending(self) -> int:
        """Messages a kill would lose: the open MCAP chunk, or everything until sqlite commits."""
        mcap = self._mcap()
        if mcap is None:
            return self._written
        return sum(len(v) for v in mcap.chunk.msgs.values())

    def flush(self) -> None:
        mcap = self._mcap()
        if mcap is None or not self.pending():
            return
        mcap.close_chunk()
        self._chunks = len(mcap.chunks)
        mcap.bio.flush()

    def close(self) -> None:
        if not self._written:  # an empty bag starts at 0, not at rosbags' "no message yet"
            self.bag.min_timestamp = 0
            mcap = self._mcap()
            if mcap is not None:
                mcap.message_start_time = 0
        self.bag.close()

    def close_unfinished(self) -> None:
        """Close after a failed write: metadata.yaml beside the chunks already on disk."""
        mcap = self._mcap()
        if mcap is None:
            self.bag.abort()
            return
        self.bag.storage = _UnfinishedMcap(mcap)  # type: ignore[assignment]
        self.bag.close()


class _Ros1Backend:
    """rosbags' ROS 1 writer (``.bag``); latched topics get ``latching=1``."""

    def __init__(self, path: Path, typestore: Typestore, chunk_bytes: int):
        self.bag = Ros1Writer(path)
        self.bag.chunk_threshold = chunk_bytes
        self.typestore = typestore
        self._written = 0

    def open(self) -> None:
        self.bag.open()

    def compress(self) -> None:
        """lz4 chunks, which every ROS 1 tool reads."""
        self.bag.set_compression(Ros1Writer.CompressionFormat.LZ4)

    def connect(self, topic: str, msgtype: str, latched: bool) -> Connection:
        return self.bag.add_connection(
            topic, msgtype, typestore=self.typestore, latching=1 if latched else None
        )

    def serialize(self, msg: Any, msgtype: str) -> memoryview:
        return self.typestore.serialize_ros1(msg, msgtype)

    def write(self, connection: Connection, stamp_ns: int, data: memoryview) -> None:
        self.bag.write(connection, stamp_ns, data)
        self._written += 1

    def pending(self) -> int:
        """A ROS 1 bag without its closing index is unreadable: everything is pending."""
        return self._written

    def flush(self) -> None:
        """ROS 1 chunks are written by rosbags at ``chunk_threshold``; nothing to force."""

    def close(self) -> None:
        self.bag.close()

    def close_unfinished(self) -> None:
        """A ROS 1 bag without its index needs ``rosbag reindex``; release the file."""
        bio, self.bag.bio = self.bag.bio, None
        # its buffer holds the data the failed write already reported lost
        with contextlib.suppress(OSError):
            if bio is not None:
                bio.close()


def _mcap_backend(path: Path, typestore: Typestore, chunk_bytes: int) -> _Backend:
    return _Rosbag2Backend(path, StoragePlugin.MCAP, typestore, chunk_bytes)


def _sqlite3_backend(path: Path, typestore: Typestore, chunk_bytes: int) -> _Backend:
    return _Rosbag2Backend(path, StoragePlugin.SQLITE3, typestore, chunk_bytes)


def ros2_typestore() -> Typestore:
    """The typestore rosbag2 outputs are written with (ROS 2 Jazzy), shared by every writer:
    rosbags generates each type's serializer on first use, tens of ms per output otherwise.
    Being shared, types registered on a writer's ``typestore`` are seen by every later one."""
    return jazzy_typestore()


@functools.cache
def ros1_typestore() -> Typestore:
    """ROS 1 Noetic types plus ``tf2_msgs/TFMessage``, which rosbags' Noetic store lacks."""
    typestore = get_typestore(Stores.ROS1_NOETIC)
    typestore.register(
        get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage")
    )
    return typestore


_Factory = Callable[[Path, Typestore, int], _Backend]

#: Bag formats: (backend factory, default typestore, whether the output is a directory).
FORMATS: dict[str, tuple[_Factory, Callable[[], Typestore], bool]] = {
    "rosbag2-mcap": (_mcap_backend, ros2_typestore, True),
    "rosbag2-sqlite3": (_sqlite3_backend, ros2_typestore, True),
    "ros1": (_Ros1Backend, ros1_typestore, False),
}


def looks_like_bag(path: Path) -> bool:
    """Whether ``path`` is safe to delete for ``overwrite``: a bag file or a bag directory."""
    if path.is_file():
        return path.suffix in _BAG_SUFFIXES
    return path.is_dir() and all(
        p.is_file() and p.name.endswith(_BAG_DIR_ENTRIES) for p in path.iterdir()
    )


def _prepare_output(path: Path, overwrite: bool) -> None:
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        return
    if not overwrite:
        raise ConfigError(f"output {path} already exists; pass overwrite=True or another path")
    if not looks_like_bag(path):
        raise ConfigError(f"refusing to overwrite {path}: it does not look like a bag")
    if path.is_dir():
        shutil.rmtree(path)
    else:
        path.unlink()


class BagWriter:
    """Context manager that writes messages to a bag, creating connections on first use.

    ``fmt`` is "rosbag2-mcap" (a directory with metadata.yaml and one .mcap), "rosbag2-sqlite3"
    or "ros1" (a ``.bag`` file). Messages must be built with :attr:`typestore` (ROS 2 Jazzy by
    default, ROS 1 Noetic for "ros1"), e.g. via the builders of :mod:`flint.io.ros_convert`.
    MCAP chunks are closed at ``chunk_bytes`` or, checked on each write, after
    ``flush_interval_s``; a caller that goes idle with data pending calls :meth:`flush`.
    ``compress`` writes zstd-compressed MCAP chunks (lz4 chunks for ROS 1).
    """

    def __init__(
        self,
        path: str | Path,
        fmt: str = "rosbag2-mcap",
        typestore: Typestore | None = None,
        overwrite: bool = False,
        *,
        chunk_bytes: int = 256 * 1024,
        flush_interval_s: float = 1.0,
        compress: bool = False,
    ) -> None:
        if fmt not in FORMATS:
            raise ConfigError(f"unknown bag format {fmt!r}; choose one of {', '.join(FORMATS)}")
        factory, store, is_dir = FORMATS[fmt]
        self.path = Path(path)
        self.fmt = fmt
        self.typestore: Typestore = typestore or store()
        self._check_suffix(is_dir)
        self._factory = factory
        self._overwrite = overwrite
        self._chunk_bytes = chunk_bytes
        self._flush_interval_s = flush_interval_s
        self._compress = compress
        self._backend: _Backend | None = None
        self._connections: dict[tuple[str, str], Connection] = {}
        self._last_flush = time.monotonic()
        self._failed: OutputError | None = None
        self.messages_written = 0

    def _check_suffix(self, is_dir: bool) -> None:
        if is_dir and self.path.suffix in _BAG_SUFFIXES:
            raise ConfigError(
                f"a {self.fmt} output is a directory, not {self.path.name!r}: "
                f"pass {self.path.with_suffix('')}"
            )
        if not is_dir and self.path.suffix != ".bag":
            raise ConfigError(f"a ROS 1 bag must end in .bag, got {self.path}")

    def open(self) -> BagWriter:
        """Create the output (removing an old bag there only when ``overwrite``)."""
        if self._backend is not None:
            raise BagWriterError(f"bag {self.path} is already open")
        try:
            _prepare_output(self.path, self._overwrite)
            backend = self._factory(self.path, self.typestore, self._chunk_bytes)
            if self._compress:
                backend.compress()
            backend.open()
        except OSError as exc:
            raise output_error(self.path, exc) from exc
        self._backend = backend
        self._failed = None
        self._last_flush = time.monotonic()
        return self

    def _connection(self, topic: str, msgtype: str, latched: bool = False) -> Connection:
        key = (topic, msgtype)
        if key not in self._connections:
            assert self._backend is not None
            self._connections[key] = self._backend.connect(topic, msgtype, latched)
        return self._connections[key]

    def write(self, topic: str, msg: Any, stamp_ns: int, *, latched: bool = False) -> None:
        """Serialize ``msg`` and write it on ``topic`` with log time ``stamp_ns``.

        ``latched`` (transient-local QoS / ROS 1 latching) applies when the topic is first seen.
        """
        if self._backend is None:
            raise BagWriterError(f"bag {self.path} is not open: use 'with BagWriter(...)'")
        msgtype = getattr(msg, "__msgtype__", None)
        if not isinstance(msgtype, str):
            raise BagWriterError(f"{type(msg).__name__} is not a rosbags message (no __msgtype__)")
        try:
            data = self._backend.serialize(msg, msgtype)
        except (AttributeError, TypeError, ValueError, KeyError, struct.error, SerdeError) as exc:
            raise BagWriterError(
                f"cannot serialize {msgtype} for {self.fmt} on {topic}: {exc}; "
                "build messages with this writer's typestore (BagWriter.typestore)"
            ) from exc
        if self._failed is not None:
            raise self._failed
        try:
            self._backend.write(self._connection(topic, msgtype, latched), int(stamp_ns), data)
        except OSError as exc:
            raise self._fail(exc) from exc
        self.messages_written += 1
        if time.monotonic() - self._last_flush >= self._flush_interval_s:
            self.flush()

    def _fail(self, exc: OSError) -> OutputError:
        self._failed = output_error(self.path, exc)
        return self._failed

    def write_tf(
        self, transforms: Sequence[Transform], stamp_ns: int, static: bool = False
    ) -> None:
        """Write tf edges on /tf, or on latched /tf_static when ``static``."""
        msg = tf_message(transforms, stamp_ns, self.typestore)
        self.write("/tf_static" if static else "/tf", msg, stamp_ns, latched=static)

    def flush(self) -> None:
        """Close the pending MCAP chunk and hand it to the OS, so a kill cannot lose it."""
        if self._backend is not None and self._failed is None:
            try:
                self._backend.flush()
            except OSError as exc:
                raise self._fail(exc) from exc
        self._last_flush = time.monotonic()

    @property
    def flushed_messages(self) -> int:
        """Messages that would survive a kill of this process now (all of them after close)."""
        pending = self._backend.pending() if self._backend is not None else 0
        return self.messages_written - pending

    def close(self) -> None:
        """Finish the bag: summary, footer and metadata.yaml (rosbag2) or index (ROS 1).

        After a failed write (or when finishing fails), the chunks on disk are kept with a
        metadata.yaml where it still fits. Raises OutputError when finishing itself failed (a
        failed write raised its own).
        """
        backend, self._backend = self._backend, None
        if backend is None:
            return
        reported = self._failed is not None
        if not reported:
            try:
                backend.close()
                return
            except OSError as exc:
                self._fail(exc)
        try:
            backend.close_unfinished()
        except OSError as exc:
            raise output_error(self.path, exc) from exc
        if not reported and self._failed is not None:
            raise self._failed

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
