"""The replay rig's packets on the world feed: the replayed board's identity and its recorded frames.

A replay rig (`python -m sim.rig --replay TRIAL`) sends two more packet kinds on the feed's TCP
stream (sim/feed.py), beside the world packets. Every packet starts with the same header:
4-byte magic, uint16 format version, uint16 packet size (little-endian), so a reader frames the
stream by the size and skips nothing it cannot tell apart.

* ``SKRC`` (`CALIBRATION`), sent first on every new connection: the board's alive map (8 row
  bitmasks, uint8), uint16 sensor count k, uint16 serial length s, the chips' coefficient
  registers (k × 8 bytes, row-major), the serial (s bytes of UTF-8).
* ``SKRR`` (`FRAME`): int64 ``stamp_ns`` (the frame's recorded sample time re-based onto the
  rig's monotonic clock: same machine, so comparable with the consumer's), uint64 index of the
  frame in the trial, uint32 loop (0 for the first pass), uint16 k, 2 pad bytes, then k uint16
  Padc and k uint16 Tadc (row-major). The rig sends each frame a little before its stamp.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Final

import numpy as np

from sim.takktile_sources import RecordedCounts

HEADER: Final = struct.Struct("<4sHH")
CALIBRATION_MAGIC: Final = b"SKRC"
FRAME_MAGIC: Final = b"SKRR"
REPLAY_VERSION: Final = 1
_CALIBRATION = struct.Struct("<4sHH8BHH")
_FRAME = struct.Struct("<4sHHqQIH2x")
MAX_SENSORS: Final = 48  # 8 rows of 6
_MAX_SERIAL_BYTES: Final = 255


@dataclass(frozen=True, kw_only=True)
class ReplayBoard:
    """The replayed board as the trial recorded it: what its chips hold and what it is called."""

    alive_map: tuple[int, ...]
    coefficient_bytes: bytes
    serial: str


@dataclass(frozen=True, kw_only=True)
class ReplayFrame:
    """One recorded frame as the replay rig serves it."""

    index: int
    loop: int
    counts: RecordedCounts


def encode_calibration(board: ReplayBoard) -> bytes:
    k = len(board.coefficient_bytes) // 8
    serial = board.serial.encode("utf-8")[:_MAX_SERIAL_BYTES]
    size = _CALIBRATION.size + len(board.coefficient_bytes) + len(serial)
    head = _CALIBRATION.pack(CALIBRATION_MAGIC, REPLAY_VERSION, size, *board.alive_map, k, len(serial))
    return head + board.coefficient_bytes + serial


def decode_calibration(packet: bytes) -> ReplayBoard:
    """ValueError if it is not a calibration packet of this version."""
    v = _CALIBRATION.unpack_from(packet)
    if v[0] != CALIBRATION_MAGIC or v[1] != REPLAY_VERSION or v[2] != len(packet):
        raise ValueError(f"Not a slipkit replay calibration packet (version {REPLAY_VERSION}).")
    k, serial_len = v[11], v[12]
    start = _CALIBRATION.size
    if k > MAX_SENSORS or start + 8 * k + serial_len != len(packet):
        raise ValueError("A replay calibration packet whose sizes do not add up.")
    return ReplayBoard(
        alive_map=tuple(v[3:11]),
        coefficient_bytes=bytes(packet[start : start + 8 * k]),
        serial=bytes(packet[start + 8 * k :]).decode("utf-8", "replace"),
    )


def encode_frame(frame: ReplayFrame) -> bytes:
    padc, tadc = frame.counts.padc, frame.counts.tadc
    k = len(padc)
    size = _FRAME.size + 4 * k
    head = _FRAME.pack(FRAME_MAGIC, REPLAY_VERSION, size, frame.counts.stamp_ns, frame.index, frame.loop, k)
    return head + np.asarray([*padc, *tadc], dtype="<u2").tobytes()


def decode_frame(packet: bytes) -> ReplayFrame:
    """ValueError if it is not a frame packet of this version."""
    v = _FRAME.unpack_from(packet)
    if v[0] != FRAME_MAGIC or v[1] != REPLAY_VERSION or v[2] != len(packet):
        raise ValueError(f"Not a slipkit replay frame packet (version {REPLAY_VERSION}).")
    k = v[6]
    if k > MAX_SENSORS or _FRAME.size + 4 * k != len(packet):
        raise ValueError("A replay frame packet whose sizes do not add up.")
    counts = np.frombuffer(packet, dtype="<u2", offset=_FRAME.size).astype(int).tolist()
    return ReplayFrame(
        index=v[4], loop=v[5], counts=RecordedCounts(v[3], tuple(counts[:k]), tuple(counts[k:]))
    )
