"""A trial as a ROS 2 bag: a rosbag2 directory (metadata.yaml + MCAP storage) per trial.

The trial's CDR messages are copied byte for byte, stamped with their MCAP log time (the
wall-clock receive time); every connection carries the `ros2msg` definition the trial itself
embeds for that channel (the layout the bytes were written in, which for a trial from an older
slipkit need not be today's) and the RIHS01 hash of that definition, so rosbags, Foxglove and the
ROS 2 MCAP storage plugin can decode it without slipkit installed. The trial's metadata records
go into metadata.yaml's `custom_data` as `slipkit.<record>` JSON strings.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from rosbags.interfaces import Connection
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer, WriterError

from schemas.errors import ExportError, TrialFormatError
from schemas.trial import TrialReader

log = logging.getLogger(__name__)

ROSBAG2_VERSION: Final = 9
Progress = Callable[[int], None]


@dataclass(frozen=True, slots=True)
class ExportResult:
    """One exported bag."""

    trial: Path
    bag: Path  # the rosbag2 directory
    messages: int
    topics: dict[str, int]


def bag_dir_for(trial: Path, out_dir: Path) -> Path:
    """`out_dir/<trial name without .mcap>`."""
    name = trial.name.removesuffix(".partial").removesuffix(".mcap")
    return out_dir / name


def export_trial(
    trial: Path | str,
    out_dir: Path | str,
    *,
    compress: bool = True,
    progress: Progress | None = None,
) -> ExportResult:
    """Write `trial` as the rosbag2 directory `out_dir/<trial name>`; refuses to overwrite."""
    trial, out_dir = Path(trial), Path(out_dir)
    if not out_dir.is_dir():
        raise ExportError(f"output directory {out_dir} does not exist")
    target = bag_dir_for(trial, out_dir)
    if os.path.lexists(target):  # a dangling symlink too: the bag is never written through one
        raise ExportError(f"{target} already exists; refusing to overwrite a bag")
    with TrialReader(trial) as reader:
        writer = Writer(target, version=ROSBAG2_VERSION, storage_plugin=StoragePlugin.MCAP)
        if compress:
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for name, record in sorted(reader.metadata.items()):
            writer.set_custom_data(f"slipkit.{name}", json.dumps(record, sort_keys=True))
        counts: dict[str, int] = {}
        written = 0
        try:
            writer.open()
        except WriterError as exc:
            raise ExportError(f"cannot create {target}: {exc}") from exc
        try:
            connections = _connections(writer, reader)
            for log_time_ns, channel_id, data in reader.iter_raw():
                connection = connections.get(channel_id)
                if connection is None:
                    continue
                writer.write(connection, log_time_ns, data)
                counts[connection.topic] = counts.get(connection.topic, 0) + 1
                written += 1
                if progress is not None and written % 1000 == 0:
                    progress(1000)
            writer.close()
        except BaseException as exc:
            writer.abort()
            shutil.rmtree(target, ignore_errors=True)  # ours (it did not exist): no half-written bag
            if isinstance(exc, OSError):  # a full disk, a read-only folder: not a bug
                raise ExportError(f"cannot write {target}: {exc.strerror or exc}") from exc
            raise
    if progress is not None:
        progress(written % 1000)
    log.info("exported %s to %s (%d messages)", trial, target, written)
    return ExportResult(trial=trial, bag=target, messages=written, topics=counts)


def _connections(writer: Writer, reader: TrialReader) -> dict[int, Connection]:
    connections: dict[int, Connection] = {}
    for info in sorted(reader.channels.values(), key=lambda c: c.channel_id):
        try:
            # the file's own definition: stamping today's on bytes of another layout would make
            # a bag that decodes wrongly (or not at all)
            found = reader.definition(info.topic)
        except TrialFormatError as exc:
            log.warning("%s: skipping %s (%s)", reader.path, info.topic, exc)
            continue
        connections[info.channel_id] = writer.add_connection(
            info.topic,
            info.typename,
            msgdef=info.schema_data.decode("utf-8"),
            rihs01=found.store.hash_rihs01(info.typename),
        )
    return connections
