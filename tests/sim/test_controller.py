"""The emulated controller through ur-rtde's receive interface and an independent raw client."""

from __future__ import annotations

import itertools
import time

import pytest
import rtde_receive

from sim.controller.rtde_client import RawRtdeClient
from sim.feed import FeedClient
from sim.launcher import SimRig

HOME = [0.40, -0.30, 0.25]


def distinct_timestamps(receive: rtde_receive.RTDEReceiveInterface, seconds: float) -> set[float]:
    seen: set[float] = set()
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        seen.add(receive.getTimestamp())
        time.sleep(0.0002)
    return seen


@pytest.mark.parametrize(("rig_name", "rate_hz"), [("sim_rig", 125.0), ("sim_rig_eseries", 500.0)])
def test_receive_streams_at_the_controller_rate(
    rig_name: str, rate_hz: float, request: pytest.FixtureRequest
) -> None:
    rig: SimRig = request.getfixturevalue(rig_name)
    receive = rtde_receive.RTDEReceiveInterface(rig.robot_host)
    try:
        assert receive.isConnected()
        seen = distinct_timestamps(receive, 1.0)
        # ur-rtde keeps only the newest package: polling from Python misses a few at 500 Hz.
        assert 0.8 * rate_hz <= len(seen) <= 1.05 * rate_hz
        assert receive.getActualTCPPose()[:3] == pytest.approx(HOME, abs=1e-6)
        assert receive.getActualTCPPose()[3:] == pytest.approx([3.14159265, 0, 0], abs=1e-6)
        assert receive.getRuntimeState() in (1, 2)
        assert not receive.isProtectiveStopped()
        assert len(receive.getActualQ()) == 6
    finally:
        receive.disconnect()


def test_raw_client_sees_every_cycle_with_quantised_timestamps(sim_rig_eseries: SimRig) -> None:
    with RawRtdeClient(sim_rig_eseries.robot_host) as raw:
        assert raw.negotiate(2)
        assert raw.controller_version() == (5, 11, 1, 108318)
        recipe_id, types = raw.setup_outputs(["timestamp", "actual_TCP_pose", ""], 500.0)
        assert (recipe_id, types) == (1, ["DOUBLE", "VECTOR6D"])  # trailing comma dropped
        assert raw.start()
        stamps = [raw.receive()[0] for _ in range(200)]
    steps = [round(b - a, 6) for a, b in itertools.pairwise(stamps)]
    # Controller time advances in whole ticks; a heavily loaded machine may skip a few.
    assert all(round(step / 0.002, 6).is_integer() and step > 0 for step in steps)
    assert steps.count(0.002) >= 0.9 * len(steps)


def test_recipes_follow_the_controller_rules(sim_rig: SimRig) -> None:
    with RawRtdeClient(sim_rig.robot_host) as raw, RawRtdeClient(sim_rig.robot_host) as other:
        raw.negotiate()
        other.negotiate()
        assert raw.controller_version()[:2] == (3, 15)
        assert raw.setup_outputs(["timestamp", "ft_raw_wrench"], 125.0)[1][1] == "NOT_FOUND"
        assert raw.setup_outputs(["no_such_variable"], 125.0) == (0, ["NOT_FOUND"])
        # Input recipes are numbered 1, 2, 3 per connection (ur-rtde hard-codes the ids).
        assert raw.setup_inputs(["input_int_register_40"])[0] == 1
        assert raw.setup_inputs(["input_int_register_40", "input_double_register_40"])[0] == 2
        assert other.setup_inputs(["input_double_register_41"]) == (1, ["DOUBLE"])
        assert other.setup_inputs(["input_int_register_40"]) == (0, ["IN_USE"])
        # Inputs apply even without START (the IO interface never sends it).
        raw.send_inputs(1, "i", 1234)
        reader_id, _ = other.setup_outputs(["input_int_register_40"], 125.0)
        assert reader_id == 1
        assert other.start()
        assert other.receive() == [1234]


def test_feed_streams_the_world_state(sim_rig_eseries: SimRig) -> None:
    overruns_before = int(sim_rig_eseries.faults.status()["overruns"])
    with FeedClient(*sim_rig_eseries.feed_address) as feed:
        start_ns = time.monotonic_ns()
        time.sleep(0.3)
        assert feed.connected
        sample = feed.latest()
        history = feed.history(start_ns)
    overruns = int(sim_rig_eseries.faults.status()["overruns"]) - overruns_before
    assert sample is not None
    assert 0.1 * 500 < len(history) <= 0.35 * 500
    seqs = [s.seq for s in history]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # one packet per step, none lost
    # On the controller's 2 ms grid; a wider gap only where a CPU-starved rig skipped output
    # packages (as a real controller does), which it counts as an overrun.
    gaps = [b.stamp_ns - a.stamp_ns for a, b in itertools.pairwise(history)]
    assert all(g > 0 and g % 2_000_000 == 0 for g in gaps), gaps
    assert sum(g > 2_000_000 for g in gaps) <= overruns, (gaps, overruns)
    assert abs(sample.stamp_ns - time.monotonic_ns()) < 1e9  # same clock as ours
    assert len(sample.pressure_kpa) == 6
    assert all(95.0 < p < 110.0 for p in sample.pressure_kpa)
    assert sample.tcp_pose[:3] == pytest.approx(HOME, abs=1e-6)
    assert not sample.in_contact and sample.normal_force_n == 0.0
    assert 20.0 < sample.temperature_c < 30.0
    assert not feed.connected  # closed by the context manager


def test_feed_client_reports_an_unreachable_rig() -> None:
    from sim.errors import SimConnectionError

    with pytest.raises(SimConnectionError, match="Is the simulated rig running"):
        FeedClient("127.0.0.254", connect_timeout_s=0.5).connect()
