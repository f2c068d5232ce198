"""The emulated controller under hostile clients (issue 13 item 15), fuzzed with hypothesis.

Random, truncated and oversized packages of every RTDE type, random dashboard lines, random
script chunks, random fault commands and abrupt closes (FIN, RST, half-close, abandoned) go to a
real rig process while a real ur-rtde receive interface stays connected. After each batch the rig
must be healthy (`tests.sim.rig_health`: alive, a fresh RTDEReceiveInterface gets 125 Hz, cycle
lateness bounded, nothing escaped a handler), the bystander still connected and current, and
every buffer freed once its connection closed. Examples are few (SLIPKIT_HOSTILE_SCALE=10
multiplies them) so that the file runs in well under a minute.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import re
import socket
import struct
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import rtde_receive
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from sim.controller.dashboard import MAX_LINE_BYTES
from sim.controller.rtde_client import RawRtdeClient
from sim.controller.rtde_fields import INPUT_TYPES, OUTPUT_TYPES
from sim.controller.script_port import MAX_PROGRAM_BYTES
from sim.controller.script_runtime import parse_register_offset
from sim.launcher import SimRig, SimRigConfig
from tests.sim.rig_health import assert_receives_at_rate, assert_rig_healthy

RTDE, DASHBOARD, SCRIPT, FAULTS, FEED = 30004, 29999, 30003, 30211, 30210
SCALE = int(os.environ.get("SLIPKIT_HOSTILE_SCALE", "1"))


def fuzz(examples: int) -> settings:
    return settings(
        max_examples=examples * SCALE,
        deadline=None,
        database=None,  # a rig is no pure function: replaying a stored example proves little
        phases=[Phase.explicit, Phase.generate],  # no shrinking: each example costs real sockets
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


# -- the rig and its bystander ------------------------------------------------------------------


@pytest.fixture(scope="module")
def rig() -> Iterator[SimRig]:
    """A private CB3 rig for this module (the fuzzing leaves programs and inputs behind)."""
    rig = SimRig(SimRigConfig(lifetime_s=300)).start()
    try:
        yield rig
    finally:
        rig.stop()


@pytest.fixture
def bystander(rig: SimRig) -> Iterator[rtde_receive.RTDEReceiveInterface]:
    """A real ur-rtde receive interface connected through the attack; checked after it."""
    rig.faults.command("stall 0")
    rig.faults.reset_stats()
    receive = rtde_receive.RTDEReceiveInterface(rig.robot_host)
    try:
        yield receive
        assert receive.isConnected(), "the bystander lost its RTDE connection"
        controller_now = float(rig.faults.status()["cycle"]) / 125.0
        assert controller_now - receive.getTimestamp() < 0.5, "the bystander's data is stale"
    finally:
        receive.disconnect()


class Sockets:
    """Client sockets of one batch; `close_all` ends the abandoned ones."""

    def __init__(self) -> None:
        self.open: list[socket.socket] = []

    def connect(self, host: str, port: int) -> socket.socket:
        sock = socket.create_connection((host, port), timeout=2.0)
        self.open.append(sock)
        return sock

    def close_all(self) -> None:
        for sock in self.open:
            sock.close()
        self.open.clear()


CLOSES = st.sampled_from(["fin", "rst", "half", "abandon"])


def finish(sock: socket.socket, how: str) -> None:
    """End a connection the way a client might: FIN, RST, half-close, or not at all."""
    if how == "rst":
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        sock.close()
    elif how == "fin":
        sock.close()
    elif how == "half":
        with contextlib.suppress(OSError):
            sock.shutdown(socket.SHUT_WR)
            sock.settimeout(2.0)
            while sock.recv(65536):
                pass
        sock.close()


def drain(sock: socket.socket, quiet_s: float = 0.05, max_s: float = 5.0) -> tuple[bytes, bool]:
    """What the server sends until it is quiet for `quiet_s` (or `max_s` passed); and whether
    it closed."""
    sock.settimeout(quiet_s)
    data = b""
    end = time.monotonic() + max_s
    try:
        while time.monotonic() < end:
            chunk = sock.recv(65536)
            if not chunk:
                return data, True
            data += chunk
    except TimeoutError:
        pass
    except ConnectionResetError:
        return data, True
    return data, False


def send_all(sock: socket.socket, pieces: list[bytes]) -> bool:
    """Send the pieces one by one; False if the server closed the connection meanwhile."""
    try:
        for piece in pieces:
            sock.sendall(piece)
    except (ConnectionResetError, BrokenPipeError):
        return False
    return True


def pieces_of(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    return [data[a:b] for a, b in itertools.pairwise(points) if b > a]


def assert_buffers_freed(rig: SimRig, rtde_clients: int = 1) -> None:
    """Once every client socket is closed, the rig holds no connection and no byte for them
    (but for the bystander's RTDE connection, and this status request's)."""
    deadline = time.monotonic() + 3.0
    while True:
        status = rig.faults.status()
        connections = dict(status["connections"])
        queued = dict(status["queued_bytes"])
        rtde_ok = connections.pop("rtde") == rtde_clients and queued.pop("rtde") < 65536
        connections.pop("faults")
        queued.pop("faults")
        if rtde_ok and not any(connections.values()) and not any(queued.values()):
            return
        if time.monotonic() > deadline:
            raise AssertionError(f"still open: {connections}, still queued: {queued}")
        time.sleep(0.05)


# -- RTDE -----------------------------------------------------------------------------------

#: Names of the script's command registers (offsets 0 and 24) are left out: the script runtime
#: executes what they hold (see test_non_finite_move_arguments_stop_the_program_not_the_controller).
_SAFE_INPUTS = [
    *sorted(INPUT_TYPES),
    *(f"input_int_register_{i}" for i in (8, 12, 23, 32, 47, 48)),
    *(f"input_double_register_{i}" for i in (18, 23, 42, 47, 48)),
    "input_bit_register_64",
    "input_bit_register_127",
]
_OUTPUTS = [*sorted(OUTPUT_TYPES), "output_int_register_0", "output_double_register_47", "bogus"]
_NAME_LIST = st.lists(st.sampled_from(_OUTPUTS + _SAFE_INPUTS) | st.text(max_size=12), max_size=12)
_NAMES = _NAME_LIST.map(lambda names: ",".join(names).encode("utf-8", "replace"))
_OVERSIZED_NAMES = st.integers(2049, 4000).map(lambda n: (b"timestamp," * (n // 10 + 1))[:n])
_FREQUENCY = st.floats(allow_nan=True, allow_infinity=True).map(lambda f: struct.pack(">d", f))
_RECIPE_INPUT = st.lists(st.sampled_from(_SAFE_INPUTS), min_size=1, max_size=6, unique=True)


def _package(kind: int, payload: bytes, size: int | None = None) -> bytes:
    size = 3 + len(payload) if size is None else size
    return struct.pack(">HB", size & 0xFFFF, kind) + payload


_PAYLOADS: dict[str, st.SearchStrategy[bytes]] = {
    "V": st.integers(0, 0xFFFF).map(lambda v: struct.pack(">H", v)) | st.binary(max_size=4),
    "v": st.binary(max_size=4),
    "O": st.tuples(_FREQUENCY, _NAMES | _OVERSIZED_NAMES).map(b"".join) | st.binary(max_size=12),
    "I": _NAMES | _OVERSIZED_NAMES | st.binary(max_size=12),
    "U": st.tuples(st.integers(0, 4).map(lambda i: bytes([i])), st.binary(max_size=80)).map(b"".join)
    | st.binary(max_size=3),
    "S": st.binary(max_size=2),
    "P": st.binary(max_size=2),
    "M": st.binary(max_size=40),
}


def _of_kind(kind: str) -> Callable[[bytes], bytes]:
    return lambda payload: _package(ord(kind), payload)


_ANY_PACKAGE = st.one_of(
    *(payload.map(_of_kind(kind)) for kind, payload in _PAYLOADS.items()),
    st.tuples(st.integers(0, 255), st.binary(max_size=30)).map(lambda t: _package(*t)),
    # A size field that lies: too small (under the header), or more than is sent.
    st.tuples(st.integers(0, 0xFFFF), st.binary(max_size=20)).map(lambda t: _package(ord("U"), t[1], t[0])),
)


@st.composite
def _recipe_session(draw: st.DrawFn) -> bytes:
    """A plausible client: version, input recipe, then data packages of right and wrong sizes."""
    names = draw(_RECIPE_INPUT)
    fmt = ">" + "".join(INPUT_TYPES[n].value if n in INPUT_TYPES else _register_code(n) for n in names)
    good = struct.calcsize(fmt)
    out = [_package(ord("V"), struct.pack(">H", 2)), _package(ord("I"), ",".join(names).encode())]
    for _ in range(draw(st.integers(1, 4))):
        size = draw(st.sampled_from([good, good, 0, good - 1, good + 1, draw(st.integers(0, 200))]))
        out.append(_package(ord("U"), bytes([1]) + draw(st.binary(min_size=size, max_size=size))))
    return b"".join(out)


def _register_code(name: str) -> str:
    kind = re.match(r"input_(int|double|bit)_register_", name)
    assert kind is not None
    return {"int": "i", "double": "d", "bit": "?"}[kind[1]]


_RTDE_STREAM = st.one_of(
    st.lists(_ANY_PACKAGE, max_size=10).map(b"".join),
    _recipe_session(),
    # Negotiated and started, then junk.
    st.lists(_ANY_PACKAGE, max_size=4).map(
        lambda rest: (
            _package(ord("V"), b"\x00\x02")
            + _package(ord("O"), struct.pack(">d", 125.0) + b"timestamp,actual_TCP_pose")
            + _package(ord("S"), b"")
            + b"".join(rest)
        )
    ),
)
_REPLY_KINDS = set(b"VvOISPUM")


def check_rtde_replies(data: bytes) -> None:
    """Every reply is a whole, well-formed RTDE package of a type the protocol defines."""
    pos = 0
    while len(data) - pos >= 3:
        size, kind = struct.unpack_from(">HB", data, pos)
        assert size >= 3 and kind in _REPLY_KINDS, f"bad reply header {data[pos : pos + 3]!r}"
        payload = data[pos + 3 : pos + size]
        if chr(kind) in "VSP":
            assert payload in (b"\x00", b"\x01")
        elif chr(kind) == "v":
            assert len(payload) == 16
        elif chr(kind) in "OI":
            payload.decode("ascii")  # a recipe id byte (but protocol 1 outputs), type names
        pos += size


def test_random_truncated_and_oversized_rtde_packages(rig: SimRig, bystander: Any) -> None:
    sockets = Sockets()

    @fuzz(40)
    @given(
        stream=_RTDE_STREAM,
        cuts=st.lists(st.integers(0, 10**6), max_size=3),
        truncate=st.booleans(),
        how=CLOSES,
    )
    def attack(stream: bytes, cuts: list[int], truncate: bool, how: str) -> None:
        if truncate and stream:
            stream = stream[: cuts[0] % len(stream)] if cuts else stream[:-1]
        sock = sockets.connect(rig.host, RTDE)
        send_all(sock, pieces_of(stream, cuts))
        replies, _closed = drain(sock, max_s=0.2)  # a started recipe streams without pause
        check_rtde_replies(replies)
        finish(sock, how)

    try:
        attack()
    finally:
        sockets.close_all()
    assert_rig_healthy(rig)
    assert_buffers_freed(rig)


def test_floods_are_parsed_in_slices_and_deaf_clients_closed(make_sim_rig: Callable[..., SimRig]) -> None:
    """On the 500 Hz controller: 200 000 tiny RTDE packages in a burst are all parsed without
    holding a cycle up; a dashboard client that reads none of its replies is closed once they
    pile up (each echoes a 4000-byte line)."""
    rig = make_sim_rig(controller="e-series", lifetime_s=60)
    rig.faults.reset_stats()
    with socket.create_connection((rig.host, RTDE), timeout=10) as quiet:
        quiet.sendall(_package(ord("M"), b"") * 200_000)  # text messages: no replies
        quiet.sendall(_package(ord("V"), b"\x00\x02"))
        assert recv_exactly(quiet, 4) == b"\x00\x04V\x01"  # after every M before it
    deaf = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    deaf.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    deaf.settimeout(10)
    with deaf:
        deaf.connect((rig.host, DASHBOARD))
        send_all(deaf, [b"x" * 4000 + b"\n"] * 4000)
        deadline = time.monotonic() + 10.0
        while rig.faults.status()["connections"]["dashboard"] and time.monotonic() < deadline:
            time.sleep(0.05)
        assert rig.faults.status()["connections"]["dashboard"] == 0
    assert_rig_healthy(rig, rate_hz=500.0)


def recv_exactly(sock: socket.socket, size: int) -> bytes:
    data = b""
    while len(data) < size:
        chunk = sock.recv(size - len(data))
        if not chunk:
            break
        data += chunk
    return data


def test_each_port_caps_its_connections(rig: SimRig, bystander: Any) -> None:
    sockets = Sockets()
    try:
        held = [sockets.connect(rig.host, RTDE) for _ in range(40)]
        time.sleep(0.3)
        closed = [drain(sock, 0.01)[1] for sock in held]
        # 31 besides the bystander are served; the rest are closed at once.
        assert (closed.count(False), closed.count(True)) == (31, 9)
        assert rig.faults.status()["refused_connections"] >= 9
    finally:
        sockets.close_all()
    time.sleep(0.2)
    with RawRtdeClient(rig.host) as raw:  # a slot is free again
        assert raw.negotiate(2)
    assert_rig_healthy(rig)


# -- dashboard ----------------------------------------------------------------------------------

_DASHBOARD_WORDS = [
    "PolyscopeVersion", "get serial number", "is in remote control", "robotmode", "running",
    "programState", "stop", "play", "pause", "popup hello", "load /programs/x.urp",
    "unlock protective stop", "close popup", "quit",
]  # fmt: skip
_LINE = st.one_of(
    st.sampled_from(_DASHBOARD_WORDS).map(str.encode),
    st.text(max_size=60).map(lambda t: t.encode("utf-8")),
    st.binary(max_size=120),
    st.integers(MAX_LINE_BYTES - 2, MAX_LINE_BYTES + 2).map(lambda n: b"y" * n),
    st.integers(MAX_LINE_BYTES + 3, 200_000).map(lambda n: b"z" * n),
).map(lambda line: line.replace(b"\n", b" "))


def expected_replies(lines: list[bytes]) -> tuple[int, bool]:
    """How many reply lines the dashboard owes, and whether it then closes."""
    replies = 0
    for line in lines:
        if len(line) > MAX_LINE_BYTES:
            return replies, True
        text = line.decode("utf-8", "replace").strip()
        if text:
            replies += 1
            if text.lower() == "quit":
                return replies, True
    return replies, False


def test_random_dashboard_lines(rig: SimRig, bystander: Any) -> None:
    sockets = Sockets()

    @fuzz(30)
    @given(
        lines=st.lists(_LINE, max_size=8),
        newline=st.sampled_from([b"\n", b"\r\n"]),
        tail=st.binary(max_size=50).map(lambda b: b.replace(b"\n", b"")),
        cuts=st.lists(st.integers(0, 10**6), max_size=3),
        how=CLOSES,
    )
    def attack(lines: list[bytes], newline: bytes, tail: bytes, cuts: list[int], how: str) -> None:
        sock = sockets.connect(rig.host, DASHBOARD)
        data = b"".join(line + newline for line in lines) + tail
        sent = send_all(sock, pieces_of(data, cuts))
        replies, closes = expected_replies([line + newline[:-1] for line in lines])
        received, closed = drain(sock, 0.1)
        while not closed and received.count(b"\n") < replies + 1:
            more, closed = drain(sock, 1.0)
            if not more:
                break
            received += more
        assert closed == closes
        if closes:  # closed with input unread: the reset may take replies with it
            assert received.count(b"\n") <= replies + 1
        else:
            assert sent
            assert received.startswith(b"Connected: Universal Robots Dashboard Server\n")
            assert received.count(b"\n") == replies + 1
        finish(sock, how)

    try:
        attack()
    finally:
        sockets.close_all()
    assert_rig_healthy(rig)
    assert_buffers_freed(rig)


# -- script ports -------------------------------------------------------------------------------

_START = re.compile(rb"^(def|sec) \w{1,200}\(\):", re.MULTILINE)
_END = re.compile(rb"^end[ \t\r]*$", re.MULTILINE)
_SCRIPT_PIECES = st.one_of(
    st.sampled_from([
        b"def prog():\n", b"sec side():\n", b"end\n", b"  end\n", b"end", b"\n", b"endless()\n",
        b'  textmsg("hi")\n', b"global reg_offset_int = 24\n", b"global reg_offset_int = 99999\n",
        b"global reg_offset_int = " + b"9" * 5000 + b"\n", b"def bad(:\n", b"\r\n", b"\x00\xff",
    ]),
    st.binary(max_size=200),
    st.integers(1000, 80_000).map(lambda n: b"x" * n),  # 12 of them stay under the bound
)  # fmt: skip


def expected_programs(data: bytes) -> int:
    """Programs a one-shot parse of all the bytes finds and accepts."""
    complete = data.rfind(b"\n") + 1
    count, pos = 0, 0
    while (start := _START.search(data, pos, complete)) is not None:
        end = _END.search(data, start.end(), complete)
        if end is None:
            break
        # Refused: text that is not UTF-8, and offsets other than 0 and 24 (ValueError: an
        # offset of thousands of digits).
        with contextlib.suppress(ValueError):
            program = data[start.start() : end.end()].decode("utf-8")
            count += parse_register_offset(program) in (0, 24)
        pos = end.end()
    return count


def test_random_script_chunks(rig: SimRig, bystander: Any) -> None:
    sockets = Sockets()

    @fuzz(30)
    @given(
        chunks=st.lists(_SCRIPT_PIECES, max_size=12),
        port=st.sampled_from([30001, 30002, SCRIPT]),
        how=st.sampled_from(["fin", "rst", "abandon"]),
    )
    def attack(chunks: list[bytes], port: int, how: str) -> None:
        data = b"".join(chunks)
        assert len(data) < MAX_PROGRAM_BYTES
        before = rig.faults.status()["programs_received"]
        sock = sockets.connect(rig.host, port)
        assert send_all(sock, chunks)
        # A half-close, then the rig's EOF, proves it has read everything.
        sock.shutdown(socket.SHUT_WR)
        assert drain(sock, 3.0)[1]
        assert rig.faults.status()["programs_received"] - before == expected_programs(data)
        finish(sock, how)

    try:
        attack()
    finally:
        sockets.close_all()
    assert_rig_healthy(rig)
    assert_buffers_freed(rig)


def test_the_costliest_programs_cost_little_per_step(rig: SimRig) -> None:
    """A line as long as a program may be, a program of binary (not UTF-8: refused) and 500 000
    empty lines: each step's work stays bounded (`rig_health.STEP_BOUND_MS`)."""
    rig.faults.reset_stats()
    before = rig.faults.status()["programs_received"]
    long_line = b"def long():\n  # " + b"x" * (MAX_PROGRAM_BYTES - 100) + b"\nend\n"
    binary = b"def binary():\n" + bytes(range(128, 256)) * (MAX_PROGRAM_BYTES // 130) + b"\nend\n"
    for data in (long_line, binary, b"\n" * 500_000 + b"def short():\nend\n"):
        with socket.create_connection((rig.host, SCRIPT), timeout=5) as sock:
            assert send_all(sock, [data])
            sock.shutdown(socket.SHUT_WR)
            assert drain(sock, 5.0)[1]
    assert rig.faults.status()["programs_received"] - before == 2
    assert_rig_healthy(rig)


def test_a_register_offset_out_of_range_is_refused(rig: SimRig) -> None:
    before = rig.faults.status()
    for offset in (b"48", b"99999", b"7" * 5000):
        with socket.create_connection((rig.host, SCRIPT), timeout=2) as sock:
            sock.sendall(b"def rtde_control():\n  global reg_offset_int = " + offset + b"\nend\n")
    time.sleep(0.1)
    after = rig.faults.status()
    assert after["programs_refused"] - before["programs_refused"] == 3
    assert after["programs_received"] == before["programs_received"]
    assert rig.alive


# -- fault channel, feed, abrupt closes -----------------------------------------------------------

_FAULT_WORDS = ["stall", "status", "ping", "clear", "reset", "protective-stop", "drop", "bogus", "STATUS"]
_FAULT_ARG = st.one_of(
    st.sampled_from(["1e300", "inf", "-inf", "nan", "-1", "61", "0", "0.01", "1e-300", "x", "0x10"]),
    st.text(max_size=20),
)
_FAULT_LINE = st.tuples(
    st.sampled_from(_FAULT_WORDS) | st.text(max_size=10), st.lists(_FAULT_ARG, max_size=3)
).map(lambda t: " ".join([t[0], *t[1]]).replace("\n", " "))


def test_random_fault_commands(rig: SimRig) -> None:
    rig.faults.reset_stats()

    @fuzz(25)
    @given(lines=st.lists(_FAULT_LINE, min_size=1, max_size=5))
    def attack(lines: list[str]) -> None:
        with socket.create_connection((rig.host, FAULTS), timeout=3) as sock:
            reader = sock.makefile("rb")
            for line in lines:
                sock.sendall(line.encode() + b"\n")
                if not line.split():
                    continue
                reply = reader.readline()
                assert reply.startswith((b"ok", b"error ")), reply
                if line.split()[0].lower() == "stall":
                    # Only a finite stall of 0-60 s is accepted.
                    args = line.split()[1:]
                    ok = len(args) == 1 and _is_stall(args[0])
                    assert reply.startswith(b"ok") == ok, (line, reply)
        rig.faults.command("stall 0")  # whatever stall an example set, end it

    attack()
    rig.faults.reset()
    assert_rig_healthy(rig)


def _is_stall(text: str) -> bool:
    try:
        value = float(text)
    except ValueError:
        return False
    return 0 <= value <= 60


def test_abrupt_closes_on_every_port(rig: SimRig, bystander: Any) -> None:
    sockets = Sockets()

    @fuzz(25)
    @given(
        port=st.sampled_from([RTDE, DASHBOARD, 30001, 30002, SCRIPT, FEED, FAULTS]),
        data=st.binary(max_size=3000),
        read_first=st.booleans(),
        how=CLOSES,
    )
    def attack(port: int, data: bytes, read_first: bool, how: str) -> None:
        sock = sockets.connect(rig.host, port)
        send_all(sock, [data])
        if read_first:
            drain(sock, 0.02, max_s=0.05)  # the feed never falls quiet
        finish(sock, how)

    try:
        attack()
        # A burst of resets before the rig accepts any of them.
        for port in (RTDE, DASHBOARD, SCRIPT, FEED, FAULTS):
            for _ in range(10):
                sock = socket.socket()
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
                sock.connect((rig.host, port))
                sock.close()
    finally:
        sockets.close_all()
    assert_rig_healthy(rig)
    assert_buffers_freed(rig)


# -- beyond the ports: a hook the script runtime needs ----------------------------------------


def test_non_finite_move_arguments_stop_the_program_not_the_controller(
    make_sim_rig: Callable[..., SimRig],
) -> None:
    rig = make_sim_rig(lifetime_s=30)
    with socket.create_connection((rig.host, SCRIPT), timeout=2) as sock:
        sock.sendall(b"def rtde_control():\nend\n")
    time.sleep(0.3)
    names = [f"input_int_register_{i}" for i in range(2)] + [f"input_double_register_{i}" for i in range(8)]
    assert rig.faults.status()["runtime_state"] == 2
    with RawRtdeClient(rig.host) as raw:
        assert raw.negotiate(2)
        recipe_id, _ = raw.setup_inputs(names)
        raw.send_inputs(recipe_id, "2i8d", 3, 0, *([float("inf")] * 8))  # moveL to infinity
        time.sleep(0.2)
    assert rig.alive
    assert rig.faults.status()["runtime_state"] == 1  # a URScript runtime error stops the program
    assert_receives_at_rate(rig)
