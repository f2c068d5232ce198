"""Open ROS 1 `.bag` files and ROS 2 bags (sqlite3 or MCAP storage) with their own definitions.

Message definitions always come from the bag itself: takktile_ros's `Raw` and `Touch` changed
between versions (int32[] or float32[] arrays, with or without a std_msgs/Header), so a type name
says nothing reliable about its layout. Each bag gets its own typestore, built from the definitions
in its connection records; a ROS 2 bag written without definitions (Foxy-era sqlite3) falls back
to the standard ROS 2 Humble types, and its custom types are reported as unknown.

This is what rosbags' `AnyReader` does for one bag, but per bag: `AnyReader` over several files
merges their definitions into one typestore, which cannot hold two variants of `takktile_ros/Raw`.
"""

from __future__ import annotations

import logging
import re
import sqlite3
import struct
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Self

from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag1 import ReaderError as ReaderError1
from rosbags.rosbag2 import Reader as Reader2
from rosbags.rosbag2 import ReaderError as ReaderError2
from rosbags.serde import SerdeError
from rosbags.typesys import (
    Stores,
    TypesysError,
    get_types_from_idl,
    get_types_from_msg,
    get_typestore,
)
from rosbags.typesys.store import Typestore

from recorder.bagimport.errors import BagReadError, UnknownTypeError
from recorder.bagimport.ros1bulk import BulkUnsupported, TopicMessages, read_topics
from schemas.closing import ClosesOnExit

log = logging.getLogger(__name__)

BagKind = Literal["ros1", "ros2"]
Decoder = Callable[[bytes], Any]

ROS1_MAGIC = b"#ROSBAG V2.0\n"
MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
IDL_SEPARATOR = "=" * 80 + "\n"

# What the storage readers raise on damaged data (lz4 and zstd raise RuntimeError/ValueError).
_READ_ERRORS = (
    ReaderError1,
    ReaderError2,
    SerdeError,
    struct.error,
    EOFError,
    OSError,
    ValueError,
    RuntimeError,
    AssertionError,
    KeyError,
    IndexError,
    sqlite3.DatabaseError,
)


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """One topic of a bag."""

    name: str
    msgtype: str
    count: int
    defined: bool  # its message definition is known, so it can be decoded


def bag_kind(path: Path) -> BagKind:
    """ROS 1 or ROS 2, from the file's magic (or a rosbag2 directory's metadata.yaml)."""
    if not path.exists():
        raise BagReadError(f"{path}: no such file or directory")
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "ros2"
        raise BagReadError(
            f"{path}: a directory without metadata.yaml is not a ROS 2 bag; "
            "pass the .mcap or .db3 file inside it instead"
        )
    try:
        with path.open("rb") as f:
            head = f.read(len(SQLITE_MAGIC))
    except OSError as exc:
        raise BagReadError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    if head.startswith(ROS1_MAGIC):
        return "ros1"
    if head.startswith(MCAP_MAGIC) and path.suffix == ".mcap":
        return "ros2"
    if head.startswith(SQLITE_MAGIC) and path.suffix == ".db3":
        return "ros2"
    if not head:
        raise BagReadError(f"{path}: empty file, not a bag")
    raise BagReadError(
        f"{path}: not a ROS bag (expected a ROS 1 .bag, a ROS 2 bag directory, or a ROS 2 "
        ".mcap/.db3 storage file)"
    )


class BagFile(ClosesOnExit):
    """One bag, open for reading. Use as a context manager."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.kind: BagKind = bag_kind(self.path)
        self._reader: Reader1 | Reader2 | None = None
        self.typestore: Typestore = get_typestore(Stores.EMPTY)
        self._undefined: dict[str, str] = {}  # msgtype -> why it cannot be decoded
        self._connections: list[Connection] = []

    # -- lifecycle -------------------------------------------------------------------------
    def open(self) -> Self:
        reader: Reader1 | Reader2 = Reader1(self.path) if self.kind == "ros1" else Reader2(self.path)
        try:
            reader.open()
        except _READ_ERRORS as exc:
            raise BagReadError(
                f"{self.path}: not a readable bag ({_reason(exc)}){_hint(self.kind, exc)}"
            ) from exc
        self._reader = reader
        self._connections = list(reader.connections)
        try:
            self._build_typestore()
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        reader, self._reader = self._reader, None
        if reader is not None:
            try:
                reader.close()
            except _READ_ERRORS as exc:
                log.debug("closing %s: %s", self.path, exc)

    def __enter__(self) -> Self:
        return self.open()

    # -- what it holds ---------------------------------------------------------------------
    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Every topic, by name (a topic recorded with two types keeps the first)."""
        topics: dict[str, TopicInfo] = {}
        for info_name, info in self._require_open().topics.items():
            msgtype = info.msgtype or (info.connections[0].msgtype if info.connections else "")
            topics[info_name] = TopicInfo(info_name, msgtype, info.msgcount, msgtype not in self._undefined)
        return topics

    @property
    def start_ns(self) -> int:
        return int(self._require_open().start_time)

    @property
    def end_ns(self) -> int:
        return int(self._require_open().end_time)

    def fields(self, msgtype: str) -> list[tuple[str, Any]]:
        """The (name, rosbags field description) pairs of a type, for mapping fields by name."""
        self.require_defined(msgtype)
        return list(self.typestore.fielddefs[msgtype][1])

    def require_defined(self, msgtype: str, topic: str = "") -> None:
        """Raise UnknownTypeError unless `msgtype` can be decoded."""
        reason = self._undefined.get(msgtype)
        if reason is None and msgtype in self.typestore.fielddefs:
            return
        where = f" (topic {topic})" if topic else ""
        reason = reason or "no definition in the bag"
        raise UnknownTypeError(f"{self.path}: message type {msgtype}{where} cannot be decoded: {reason}")

    def decoder(self, topic: str) -> Decoder:
        """A function decoding one raw message of `topic` into a rosbags message object."""
        info = self.topics.get(topic)
        if info is None:
            raise UnknownTypeError(f"{self.path}: no topic {topic}")
        msgtype = info.msgtype
        self.require_defined(msgtype, topic)
        store = self.typestore
        if self.kind == "ros1":
            return lambda raw: store.deserialize_ros1(raw, msgtype)
        return lambda raw: store.deserialize_cdr(raw, msgtype)

    def messages(self, topics: Collection[str]) -> Iterator[tuple[str, int, bytes]]:
        """(topic, receive time ns, raw bytes) of the given topics in receive-time order."""
        reader = self._require_open()
        wanted = set(topics)
        connections = [c for c in self._connections if c.topic in wanted]
        if not connections:
            return
        count = 0
        iterator = reader.messages(connections=connections)
        while True:
            try:
                item = next(iterator)
            except StopIteration:
                return
            except _READ_ERRORS as exc:
                raise BagReadError(
                    f"{self.path}: damaged data after {count} messages ({_reason(exc)})"
                ) from exc
            count += 1
            yield item[0].topic, int(item[1]), item[2]

    def bulk_messages(self, topics: Collection[str]) -> dict[str, TopicMessages]:
        """The messages of `topics` as arrays, per topic in `messages`' order (ROS 1 bags only).
        Raises BulkUnsupported when the bag must be read message by message instead."""
        reader = self._require_open()
        if not isinstance(reader, Reader1):
            raise BulkUnsupported("a ROS 2 bag")
        try:
            return read_topics(self.path, reader, self._connections, topics)
        except BulkUnsupported:
            raise
        except _READ_ERRORS as exc:  # damaged: the message-by-message path says where
            raise BulkUnsupported(_reason(exc)) from exc

    # -- internals -------------------------------------------------------------------------
    def _require_open(self) -> Reader1 | Reader2:
        if self._reader is None:
            raise BagReadError(f"{self.path} is not open")
        return self._reader

    def _build_typestore(self) -> None:
        typs: dict[str, Any] = {}
        missing: set[str] = set()
        for connection in self._connections:
            if connection.msgtype in typs:
                continue
            try:
                parsed = _parse_definition(connection)
            except (TypesysError, ValueError, KeyError) as exc:
                self._undefined[connection.msgtype] = f"its definition does not parse ({_reason(exc)})"
                continue
            if parsed is None:
                missing.add(connection.msgtype)
                continue
            for name, definition in parsed.items():
                typs.setdefault(name, definition)
        if missing:
            # Bags written without definitions: standard types only (the ROS 2 default set).
            standard = get_typestore(Stores.ROS2_HUMBLE if self.kind == "ros2" else Stores.ROS1_NOETIC)
            for name, definition in standard.fielddefs.items():
                typs.setdefault(name, definition)
            for msgtype in missing - typs.keys():
                self._undefined[msgtype] = "the bag holds no definition and it is not a standard ROS type"
        store = get_typestore(Stores.EMPTY)
        try:
            store.register(typs)
        except TypesysError as exc:
            raise BagReadError(f"{self.path}: inconsistent message definitions ({_reason(exc)})") from exc
        self.typestore = store


def _parse_definition(connection: Connection) -> dict[str, Any] | None:
    """The types a connection's embedded definition declares; None when it has none."""
    msgdef = connection.msgdef
    if msgdef.format == MessageDefinitionFormat.NONE or not msgdef.data.strip():
        return None
    if msgdef.format == MessageDefinitionFormat.MSG:
        return dict(get_types_from_msg(msgdef.data, connection.msgtype))
    typs: dict[str, Any] = {}
    if msgdef.data.startswith(f"{IDL_SEPARATOR}IDL: "):
        for part in msgdef.data.split(IDL_SEPARATOR)[1:]:
            _, idl = part.split("\n", 1)
            typs.update(get_types_from_idl(idl))
    else:
        typs.update(get_types_from_idl(msgdef.data))
    return typs


def _reason(exc: BaseException) -> str:
    text = " ".join(str(a) for a in exc.args) if exc.args else ""
    text = re.sub(r"\('(.*?)',\)", r"\1", text)  # rosbags nests args tuples in its messages
    return (text or type(exc).__name__).rstrip(".")


def _hint(kind: BagKind, exc: BaseException) -> str:
    text = _reason(exc).lower()
    if kind == "ros1" and "not indexed" in text:
        return "; the recording was probably interrupted: run `rosbag reindex` on it first"
    if kind == "ros1" and ("damaged" in text or "could not be read" in text):
        return "; the file looks truncated or damaged: `rosbag reindex` may recover it"
    if "end magic" in text or "truncated" in text:
        return "; the file looks truncated: recover it with `mcap recover` first"
    return ""
