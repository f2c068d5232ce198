"""Issue 13 item 15: the emulated controller (``slipkit sim``) survives each reproduced attack.

One replay per case of the issue: a 3-byte ``V`` package, a short setup-outputs package, a short
input-data package, 100 connect+RST, ``stall 1e300`` on the fault port, a 20 MB dashboard line,
a script program without ``end``, and script connections closed holding their buffers. After
each, the rig must still be healthy (`tests.sim.rig_health`).
"""

from __future__ import annotations

import socket
import struct
import time
from collections.abc import Callable

import pytest

from sim.controller.rtde_client import RawRtdeClient
from sim.errors import SimConnectionError
from sim.launcher import SimRig
from tests.sim.rig_health import assert_rig_healthy, rss_kib

RTDE, DASHBOARD, SCRIPT = 30004, 29999, 30003


@pytest.fixture
def rig(make_sim_rig: Callable[..., SimRig]) -> SimRig:
    """A private CB3 rig (several of these attacks killed it), stats reset after start-up."""
    rig = make_sim_rig(lifetime_s=60)
    rig.faults.reset_stats()
    return rig


def recv_exactly(sock: socket.socket, size: int) -> bytes:
    data = b""
    while len(data) < size:
        chunk = sock.recv(size - len(data))
        if not chunk:
            break
        data += chunk
    return data


def closed_by_peer(sock: socket.socket, timeout_s: float = 3.0) -> bool:
    """True when the other side closes the connection (EOF or reset) within the timeout."""
    sock.settimeout(timeout_s)
    try:
        while sock.recv(65536):
            pass
    except ConnectionResetError:
        return True
    except TimeoutError:
        return False
    return True


def send_until_closed(sock: socket.socket, data: bytes, timeout_s: float = 10.0) -> bool:
    """Send `data`; True if the peer closed the connection before all of it went."""
    sock.settimeout(timeout_s)
    try:
        sock.sendall(data)
    except (ConnectionResetError, BrokenPipeError):
        return True
    return closed_by_peer(sock, 2.0)


def test_a_v_package_without_payload_is_answered_not_accepted(rig: SimRig) -> None:
    with socket.create_connection((rig.host, RTDE), timeout=3) as sock:
        sock.sendall(b"\x00\x03V")
        assert recv_exactly(sock, 4) == b"\x00\x04V\x00"  # REQUEST_PROTOCOL_VERSION: not accepted
        sock.sendall(b"\x00\x05V\x00\x02")  # the same connection still negotiates
        assert recv_exactly(sock, 4) == b"\x00\x04V\x01"
    assert_rig_healthy(rig)


def test_a_short_setup_outputs_package_gets_recipe_id_zero(rig: SimRig) -> None:
    with RawRtdeClient(rig.host) as raw:
        assert raw.negotiate(2)
        raw.send_package("O", b"\x40\x5f\x40")  # 3 of the frequency's 8 bytes
        assert raw.read_package() == ("O", b"\x00")
        assert raw.setup_outputs(["timestamp"], 125.0) == (1, ["DOUBLE"])
    assert_rig_healthy(rig)


def test_a_short_input_data_package_closes_that_connection_only(rig: SimRig) -> None:
    with RawRtdeClient(rig.host) as bystander, RawRtdeClient(rig.host) as raw:
        assert bystander.negotiate(2)
        assert bystander.setup_outputs(["timestamp"], 125.0)[0] == 1
        assert bystander.start()
        assert raw.negotiate(2)
        assert raw.setup_inputs(["input_int_register_24"]) == (1, ["INT32"])
        raw.send_package("U", b"\x01\x00")  # recipe 1 takes 4 bytes of INT32, not 1
        with pytest.raises(SimConnectionError, match="closed"):
            raw.read_package()
        first = bystander.receive()[0]
        time.sleep(0.1)
        assert bystander.receive()[0] > first
    assert_rig_healthy(rig)


def test_a_hundred_connections_reset_at_once_leave_the_listener_serving(rig: SimRig) -> None:
    for _ in range(100):
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # close = RST
        sock.connect((rig.host, RTDE))
        sock.close()
    time.sleep(0.2)
    status = assert_rig_healthy(rig)
    assert status["connections"]["rtde"] == 0  # type: ignore[index]


def test_a_stall_out_of_bounds_is_refused(rig: SimRig) -> None:
    for seconds in ("1e300", "inf", "nan", "-1", "61"):
        with pytest.raises(
            SimConnectionError, match=rf"error a stall takes 0 to 60 seconds \(got {seconds}\)"
        ):
            rig.faults.command(f"stall {seconds}")
    with pytest.raises(SimConnectionError, match="usage: stall SECONDS"):
        rig.faults.command("stall")
    assert rig.faults.command("ping") == "pong"
    assert_rig_healthy(rig)


def test_a_20_mb_dashboard_line_closes_that_connection_in_time(rig: SimRig) -> None:
    with socket.create_connection((rig.host, DASHBOARD), timeout=3) as sock:
        assert sock.recv(100).startswith(b"Connected: Universal Robots Dashboard Server")
        assert send_until_closed(sock, b"x" * 20_000_000)
    with socket.create_connection((rig.host, DASHBOARD), timeout=3) as sock:
        reader = sock.makefile("rb")
        assert reader.readline().startswith(b"Connected")
        sock.sendall(b"get robot model\n")
        assert reader.readline() == b"UR10\n"
    status = assert_rig_healthy(rig)
    assert status["queued_bytes"]["dashboard"] == 0  # type: ignore[index]


def test_a_script_program_without_end_is_cut_off_in_time(rig: SimRig) -> None:
    program = b"def unending():\n" + b'  textmsg("still going")\n' * 200_000  # 5.4 MB, no end
    with socket.create_connection((rig.host, SCRIPT), timeout=3) as sock:
        assert send_until_closed(sock, program)
    status = assert_rig_healthy(rig)
    assert status["programs_received"] == 0
    assert status["queued_bytes"]["script30003"] == 0  # type: ignore[index]


def test_closed_script_connections_free_their_buffers(rig: SimRig) -> None:
    # 0.9 MB of an unfinished program (under the 1 MiB bound) per connection, then a close.
    partial = b"def unfinished():\n" + b"  sleep(0.01)\n" * 66_000

    def send_and_close() -> None:
        with socket.create_connection((rig.host, SCRIPT), timeout=3) as sock:
            sock.sendall(partial)
            sock.shutdown(socket.SHUT_WR)
            assert closed_by_peer(sock, 20.0)  # the rig read it all, then closed its side

    send_and_close()  # the allocator's first growth
    before_kib = rss_kib(rig)
    for _ in range(16):
        send_and_close()
    grown_mib = (rss_kib(rig) - before_kib) / 1024
    assert grown_mib < 6, f"{grown_mib:.1f} MiB kept after 16 closed connections of 0.9 MB"
    status = assert_rig_healthy(rig)
    assert status["connections"]["script30003"] == 0  # type: ignore[index]
    assert status["queued_bytes"]["script30003"] == 0  # type: ignore[index]
