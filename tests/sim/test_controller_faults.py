"""Fault hooks, process lifetime and start-up errors of the simulated rig."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import rtde_receive

from sim.errors import SimError, SimStartError
from sim.launcher import SimRig, SimRigConfig, find_free_host

ROOT = Path(__file__).resolve().parents[2]


def wait_until(predicate: Callable[[], bool], timeout_s: float = 3.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


def test_drop_closes_rtde_and_reconnect_recovers(sim_rig: SimRig) -> None:
    receive = rtde_receive.RTDEReceiveInterface(sim_rig.robot_host)
    try:
        sim_rig.faults.drop_rtde()
        assert wait_until(lambda: not receive.isConnected())
        frozen = receive.getTimestamp()
        time.sleep(0.05)
        assert receive.getTimestamp() == frozen  # getters keep the last values
        assert receive.reconnect()
        assert wait_until(lambda: receive.getTimestamp() > frozen)
    finally:
        receive.disconnect()


def test_stall_freezes_the_stream_for_the_given_time(sim_rig: SimRig) -> None:
    receive = rtde_receive.RTDEReceiveInterface(sim_rig.robot_host)
    try:
        sim_rig.faults.stall(0.5)
        time.sleep(0.05)
        frozen = receive.getTimestamp()
        time.sleep(0.2)
        assert receive.getTimestamp() == frozen
        assert wait_until(lambda: receive.getTimestamp() > frozen, timeout_s=2.0)
        assert receive.isConnected()
        # Controller time kept running through the stall: the gap shows in the timestamps.
        assert receive.getTimestamp() - frozen >= 0.35
    finally:
        receive.disconnect()


def test_dashboard_answers_what_ur_rtde_asks(sim_rig_eseries: SimRig) -> None:
    with socket.create_connection((sim_rig_eseries.robot_host, 29999), timeout=2) as sock:
        reader = sock.makefile("rb")
        assert reader.readline().startswith(b"Connected: Universal Robots Dashboard Server")
        for command, reply in [
            (b"PolyscopeVersion", b"URSoftware 5.11.1.108318"),
            (b"get serial number", b"20185500042"),
            (b"is in remote control", b"true"),
            (b"stop", b"Stopped"),
            (b"bogus", b"could not understand: 'bogus'"),
        ]:
            sock.sendall(command + b"\n")
            assert reader.readline().startswith(reply)


def test_fault_channel_rejects_unknown_commands(sim_rig: SimRig) -> None:
    with pytest.raises(SimError, match="unknown fault command"):
        sim_rig.faults.command("explode")
    assert sim_rig.faults.command("ping") == "pong"


def test_rig_stops_after_its_lifetime(make_sim_rig: Callable[..., SimRig]) -> None:
    rig = make_sim_rig(lifetime_s=0.8)
    assert rig.wait(timeout_s=5.0) == 0


def test_sigterm_stops_the_rig_cleanly(make_sim_rig: Callable[..., SimRig]) -> None:
    rig = make_sim_rig()
    rig.stop()
    assert rig.exit_code == 0
    assert not rig.alive


def test_rig_dies_with_its_parent() -> None:
    parent_code = textwrap.dedent(
        """
        import sys, time
        from sim.launcher import SimRig, SimRigConfig
        rig = SimRig(SimRigConfig()).start()
        print(rig.pid, flush=True)
        time.sleep(60)
        """
    )
    parent = subprocess.Popen([sys.executable, "-c", parent_code], cwd=ROOT,
                              stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert parent.stdout is not None
        rig_pid = int(parent.stdout.readline())
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=5)

        def gone() -> bool:
            try:
                os.kill(rig_pid, 0)
            except ProcessLookupError:
                return True
            # A zombie (exited, not yet reaped by init) counts as gone.
            stat = Path(f"/proc/{rig_pid}/stat").read_text()
            return stat.rsplit(")", 1)[1].split()[0] == "Z"

        assert wait_until(gone, timeout_s=5.0)
    finally:
        if parent.poll() is None:
            parent.kill()
        parent.wait()


def test_taken_ports_give_a_clear_error(make_sim_rig: Callable[..., SimRig]) -> None:
    rig = make_sim_rig()  # any free address (a concurrent run may take the one we would name)
    with pytest.raises(SimStartError, match=r"cannot bind the rig's ports .* Another rig"):
        SimRig(SimRigConfig(host=rig.host)).start()
    assert rig.alive  # the first rig is untouched


def test_free_host_skips_a_busy_address(make_sim_rig: Callable[..., SimRig]) -> None:
    rig = make_sim_rig()
    octet = int(rig.host.rsplit(".", 1)[1])
    with pytest.raises(SimStartError, match="No free loopback address"):
        find_free_host(first=octet, last=octet)  # the only address it may pick is busy
    for _ in range(20):  # wherever its random start falls
        assert find_free_host(first=octet, last=octet + 4) != rig.host


def test_non_loopback_hosts_are_refused() -> None:
    with pytest.raises(SimError, match="loopback addresses only"):
        SimRigConfig(host="192.168.1.10")
    result = subprocess.run(
        [sys.executable, "-c", "from slipkit.cli import main; main()", "sim", "--host", "10.1.2.3"],
        cwd=ROOT, capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert result.returncode != 0
    assert "error: The simulated rig serves loopback addresses only" in result.stderr
