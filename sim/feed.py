"""The world-state feed: the rig streams one fixed-size packet per simulation step on TCP 30210.

Consumers (the emulated TakkTile board, tests comparing ground truth with recorded data) use
`FeedClient`::

    with FeedClient("127.0.0.2") as feed:
        sample = feed.latest()            # WorldSample | None
        recent = feed.history(since_ns)   # samples with stamp_ns > since_ns, oldest first

Packet layout (`FEED_PACKET`, little-endian, `FEED_PACKET.size` bytes): magic ``b"SKWF"``,
uint16 format version (`FEED_VERSION`), uint16 packet size, uint64 sequence number, int64
``stamp_ns`` (the rig's ``time.monotonic_ns()`` of the state: same machine, so comparable with
the consumer's clock), float64 controller time (s), 6 float64 taxel absolute pressures (kPa,
channels 0..5), float64 fingertip temperature (°C), 6 float64 TCP pose (base frame, m and
rotation vector), 6 float64 TCP twist (m/s, rad/s), 6 float64 contact wrench (environment on
tool, base frame, N and N·m about the TCP), float64 normal force (N), 3 float64 contact point
(base frame, m; zeros without contact), uint8 flags (bit 0 in contact, bit 1 translational
slip, bit 2 rotational slip), 7 pad bytes.

A replay rig (``--replay TRIAL``) also sends the replayed board's identity on connect and the
trial's recorded frames (sim/replay_packets.py); every packet kind starts with the same
magic/version/size header, which the client frames the stream by. `FeedClient.replay_board` is
None from a live rig.
"""

from __future__ import annotations

import contextlib
import logging
import socket
import struct
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

from schemas.closing import ConnectsOnEnter
from sim.controller.reactor import Connection, Listener, Reactor
from sim.errors import SimConnectionError
from sim.replay_packets import (
    CALIBRATION_MAGIC,
    FRAME_MAGIC,
    HEADER,
    ReplayBoard,
    decode_calibration,
    decode_frame,
)
from sim.takktile_sources import RecordedCounts
from sim.world_state import GroundTruth, WorldState

_log = logging.getLogger(__name__)

FEED_PORT: Final = 30210
FEED_MAGIC: Final = b"SKWF"
FEED_VERSION: Final = 1
#: The one definition of the packet format (see the module docstring).
FEED_PACKET: Final = struct.Struct("<4sHHQqd6dd6d6d6dd3dB7x")

_FLAG_CONTACT, _FLAG_SLIP_T, _FLAG_SLIP_R = 1, 2, 4
_MAX_PACKET_BYTES: Final = 4096  # any packet kind; a larger size field is a corrupt stream
_RECORDED_FRAMES: Final = 512  # recorded frames kept (the rig sends them ~50 ms ahead)


@dataclass(frozen=True, kw_only=True)
class WorldSample(GroundTruth):
    """One feed packet, decoded: the ground truth of a world state as the rig sent it."""

    seq: int
    stamp_ns: int
    controller_time_s: float


def encode(seq: int, stamp_ns: int, controller_time_s: float, state: WorldState) -> bytes:
    """One feed packet for a world state."""
    flags = (
        (_FLAG_CONTACT if state.in_contact else 0)
        | (_FLAG_SLIP_T if state.slipping_translational else 0)
        | (_FLAG_SLIP_R if state.slipping_rotational else 0)
    )
    return FEED_PACKET.pack(
        FEED_MAGIC, FEED_VERSION, FEED_PACKET.size, seq, stamp_ns, controller_time_s,
        *state.pressure_kpa, state.temperature_c, *state.tcp_pose, *state.tcp_twist,
        *state.contact_wrench, state.normal_force_n, *state.contact_point, flags,
    )  # fmt: skip


def decode(packet: bytes) -> WorldSample:
    """Decode one packet; ValueError if it is not a feed packet of this version."""
    v = FEED_PACKET.unpack(packet)
    if v[0] != FEED_MAGIC or v[1] != FEED_VERSION or v[2] != FEED_PACKET.size:
        raise ValueError(f"Not a slipkit world-feed packet (version {FEED_VERSION}).")
    flags = v[-1]
    return WorldSample(
        seq=v[3],
        stamp_ns=v[4],
        controller_time_s=v[5],
        pressure_kpa=tuple(v[6:12]),
        temperature_c=v[12],
        tcp_pose=tuple(v[13:19]),
        tcp_twist=tuple(v[19:25]),
        contact_wrench=tuple(v[25:31]),
        normal_force_n=v[31],
        contact_point=tuple(v[32:35]),
        in_contact=bool(flags & _FLAG_CONTACT),
        slipping_translational=bool(flags & _FLAG_SLIP_T),
        slipping_rotational=bool(flags & _FLAG_SLIP_R),
    )


class _FeedConnection(Connection):
    """Consumers send nothing; anything received is ignored (`Connection.consume`)."""

    def __init__(self, sock: socket.socket, reactor: Reactor, greeting: bytes = b"") -> None:
        super().__init__(sock, reactor)
        if greeting:
            self.send(greeting)


class FeedServer:
    """The rig side: publishes a packet per step to every connected consumer.

    `greeting` (a replay rig's) gives the bytes each new connection gets first.
    """

    def __init__(
        self,
        reactor: Reactor,
        host: str,
        port: int = FEED_PORT,
        *,
        max_connections: int = 32,
        greeting: Callable[[], bytes] | None = None,
    ) -> None:
        def connect(sock: socket.socket, r: Reactor) -> _FeedConnection:
            return _FeedConnection(sock, r, greeting() if greeting is not None else b"")

        self._listener: Listener = reactor.listen(
            host, port, connect, "feed", max_connections=max_connections
        )
        self._seq = 0

    def send_all(self, packet: bytes) -> None:
        """One packet of another kind (a replay's recorded frame) to every consumer."""
        for conn in self._listener.live():
            conn.send(packet, droppable=True)

    @property
    def client_count(self) -> int:
        return len(self._listener.live())

    def publish(self, stamp_ns: int, state: WorldState, controller_time_s: float) -> None:
        clients = self._listener.live()
        self._seq += 1
        if not clients:
            return
        packet = encode(self._seq, stamp_ns, controller_time_s, state)
        for conn in clients:
            conn.send(packet, droppable=True)


class FeedClient(ConnectsOnEnter):
    """The consumer side: a background thread keeps the latest sample and a bounded history."""

    def __init__(
        self,
        host: str,
        port: int = FEED_PORT,
        *,
        history_len: int = 30000,
        connect_timeout_s: float = 5.0,
    ) -> None:
        if history_len < 1:
            raise ValueError("FeedClient history_len must be at least 1.")
        self.host = host
        self.port = port
        self.connect_timeout_s = connect_timeout_s
        self._history: deque[WorldSample] = deque(maxlen=history_len)
        self._frames: deque[RecordedCounts] = deque(maxlen=_RECORDED_FRAMES)
        self._replay_board: ReplayBoard | None = None
        self._first_packet = threading.Event()
        self._lock = threading.Lock()
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._connected = False
        self.samples_received = 0

    def connect(self) -> None:
        """Connect and start the reader thread; SimConnectionError if the rig is unreachable."""
        if self._thread is not None:
            return
        try:
            sock = socket.create_connection((self.host, self.port), self.connect_timeout_s)
        except OSError as exc:
            raise SimConnectionError(
                f"Cannot connect to the world feed at {self.host}:{self.port}: {exc}. "
                "Is the simulated rig running (slipkit sim)?"
            ) from exc
        sock.settimeout(None)
        self._sock = sock
        self._connected = True
        self._thread = threading.Thread(target=self._read_loop, name="feed-reader", daemon=True)
        self._thread.start()

    def close(self) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
            sock.close()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._connected = False

    @property
    def connected(self) -> bool:
        """True while the reader thread is receiving from the rig."""
        return self._connected

    def wait_first_packet(self, timeout_s: float) -> bool:
        """Wait until the first packet arrived (a rig sends one every cycle); False on timeout."""
        return self._first_packet.wait(timeout_s)

    @property
    def replay_board(self) -> ReplayBoard | None:
        """The replayed board a replay rig announced on connect; None from a live rig."""
        with self._lock:
            return self._replay_board

    def recorded_frame(self, now_ns: int) -> RecordedCounts | None:
        """From a replay rig: the newest recorded frame whose stamp is at or before `now_ns` (the
        oldest received while none is yet), None before any arrived."""
        with self._lock:
            for frame in reversed(self._frames):
                if frame.stamp_ns <= now_ns:
                    return frame
            return self._frames[0] if self._frames else None

    def latest(self) -> WorldSample | None:
        """The newest sample, or None before the first one arrives."""
        with self._lock:
            return self._history[-1] if self._history else None

    def history(self, since_ns: int = -(2**63)) -> list[WorldSample]:
        """Buffered samples with ``stamp_ns > since_ns``, oldest first (bounded buffer)."""
        with self._lock:
            return [s for s in self._history if s.stamp_ns > since_ns]

    def _read_loop(self) -> None:
        sock = self._sock
        buffer = bytearray()
        try:
            while sock is not None:
                chunk = sock.recv(65536)
                if not chunk:
                    break
                buffer += chunk
                while len(buffer) >= HEADER.size:
                    magic, _version, size = HEADER.unpack_from(buffer)
                    if not HEADER.size <= size <= _MAX_PACKET_BYTES:
                        raise ValueError(f"a feed packet of {size} bytes")
                    if len(buffer) < size:
                        break
                    packet = bytes(buffer[:size])
                    del buffer[:size]
                    self._take(magic, packet)
                    self._first_packet.set()
        except (OSError, ValueError, struct.error) as exc:
            _log.debug("world feed reader stopped: %s", exc)
        finally:
            self._connected = False

    def _take(self, magic: bytes, packet: bytes) -> None:
        if magic == FRAME_MAGIC:
            frame = decode_frame(packet).counts
            with self._lock:
                self._frames.append(frame)
        elif magic == CALIBRATION_MAGIC:
            board = decode_calibration(packet)
            with self._lock:
                self._replay_board = board
        else:
            sample = decode(packet)
            with self._lock:
                self._history.append(sample)
            self.samples_received += 1
