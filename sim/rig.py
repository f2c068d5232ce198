"""The simulated rig process: ``python -m sim.rig --host 127.0.0.2 --controller cb3 ...``.

One process; one thread runs the controller: a socket reactor serves the emulated controller's
ports (RTDE 30004, dashboard 29999, script 30001-30003), the world-state feed (30210) and the
fault channel (30211) between controller deadlines; at each deadline (absolute:
``t0 + k * period``) the controller and the world advance one cycle and every client gets its
data. The wrist FT300 (sim/rig_ft300_devices.py) serves its URCap stream (63351) and its serial
pty from two threads of its own, fed the newest reading each cycle. It must run in its own
process: ur-rtde's constructors block holding the GIL (docs/hardware.md §6, pitfall 1).

With ``--replay TRIAL`` (``--loop``) the world model is replaced by a recorded trial
(sim/replay_feed.py): the controller serves the trial's arm state, the feed its recorded
barometer frames, and the controller accepts no program (docs/hardware.md §7).

It prints one line ``READY <host> <ports...>`` on stdout once every port is bound. It stops on
SIGTERM/SIGINT, after ``--lifetime-s``, and when its parent dies (PR_SET_PDEATHSIG plus a poll of
the parent pid).
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import ipaddress
import json
import logging
import math
import os
import signal
import sys
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

import numpy as np

from sim.controller.controller import Controller, ControllerConfig, Generation
from sim.controller.dashboard import DashboardConnection, DashboardContext
from sim.controller.faults import FAULT_PORT, MAX_STALL_S, FaultConnection, Handler
from sim.controller.reactor import Reactor
from sim.controller.rtde_server import InputOwners, RtdeConnection, RtdeContext
from sim.controller.script_port import ScriptConnection
from sim.controller.script_runtime import parse_register_offset
from sim.errors import SimConfigError, SimError
from sim.feed import FEED_PORT, FeedServer
from sim.replay_packets import encode_frame
from sim.rig_ft300_devices import FT300_URCAP_PORT, RigFt300Config, RigFt300Devices
from sim.world import SURFACES, World, WorldConfig
from sim.world_rotations import Mat, Vec, rotvec_to_matrix
from sim.world_state import WorldState

if TYPE_CHECKING:
    from sim.replay_feed import ReplayFeed

_log = logging.getLogger("sim.rig")

RTDE_PORT = 30004
DASHBOARD_PORT = 29999
SCRIPT_PORTS = (30001, 30002, 30003)
ALL_PORTS = (RTDE_PORT, DASHBOARD_PORT, *SCRIPT_PORTS, FEED_PORT, FAULT_PORT, FT300_URCAP_PORT)
MAX_SEED = 2**32 - 1  # numpy seed sequences take any non-negative int; keep seeds to 32 bits
_MAX_CATCH_UP_CYCLES = 50
_MAX_BURST_CYCLES = 3
_LATENESS_WINDOW = 2500
_HOUSEKEEPING_NS = 250_000_000
_PR_SET_PDEATHSIG = 1
_PR_SET_TIMERSLACK = 29
_TIMER_SLACK_NS = 1000
#: Register offsets ur-rtde's script can carry (0, or 24 with upper-range registers).
_REGISTER_OFFSETS = (0, 24)
#: Connections each port serves at once (a reconnecting client closes its old ones).
_MAX_CONNECTIONS = {"rtde": 32, "dashboard": 32, "script": 16, "feed": 32, "faults": 16}


def require_loopback(host: str) -> str:
    """The host as an IPv4 loopback address, or SimConfigError."""
    address = "127.0.0.1" if host == "localhost" else host
    try:
        ok = ipaddress.ip_address(address).is_loopback and ":" not in address
    except ValueError:
        ok = False
    if not ok:
        raise SimConfigError(
            f"The simulated rig serves loopback addresses only (127.0.0.1, 127.0.0.2, ...), not {host!r}."
        )
    return address


@dataclass(frozen=True, kw_only=True)
class RigConfig:
    """Everything the rig process needs."""

    host: str = "127.0.0.1"
    generation: Generation = "cb3"
    version: str = ""
    surface: str = "planar"
    seed: int = 0
    lifetime_s: float = 3600.0
    capture_script: Path | None = None
    parent_pid: int = 0  # 0: the parent at start-up
    ft300_link: Path | None = None  # a symlink to the FT300's pty (None: use the pty's own path)
    ft300_latency_ms: float = 16.0  # the emulated FTDI adapter's latency timer (its default)
    replay: Path | None = None  # serve this recorded trial instead of the world model
    loop: bool = False  # start the replayed trial again after its end (else hold its last state)

    def __post_init__(self) -> None:
        object.__setattr__(self, "host", require_loopback(self.host))
        if self.surface not in SURFACES:
            raise SimConfigError(f"Surface {self.surface!r} is not one of {', '.join(SURFACES)}.")
        if not math.isfinite(self.lifetime_s) or self.lifetime_s <= 0:
            raise SimConfigError(
                f"The rig's lifetime must be a finite, positive number of seconds (got {self.lifetime_s})."
            )
        if not 0 <= self.seed <= MAX_SEED:
            raise SimConfigError(f"The world seed must be between 0 and {MAX_SEED} (got {self.seed}).")
        if not (math.isfinite(self.ft300_latency_ms) and 1 <= self.ft300_latency_ms <= 255):
            raise SimConfigError(
                f"The FT300 adapter's latency timer takes 1 to 255 ms (got {self.ft300_latency_ms})."
            )


class _StillWorld:
    """The world of a replay rig's controller: nothing to touch (the recorded trial is the world)."""

    def step(self, position: Vec, rot: Mat, v: Vec, w: Vec, dt_s: float) -> Vec:
        return np.zeros(6)

    def reset(self) -> None:
        pass


class Rig:
    """The rig's servers and simulation loop."""

    def __init__(self, config: RigConfig) -> None:
        self.config = config
        self.world = World(WorldConfig(surface=config.surface, seed=config.seed))
        self.replay: ReplayFeed | None = None
        if config.replay is not None:  # polars and the trial reader: only a replay loads them
            from sim.replay_feed import ReplayFeed
            from sim.replay_trial import RecordedTrial

            self.replay = ReplayFeed(RecordedTrial.load(config.replay), loop=config.loop)
        ctrl_config = ControllerConfig(generation=config.generation, version=config.version, seed=config.seed)
        self.controller = Controller(ctrl_config, _StillWorld() if self.replay else self.world)
        self.stop_requested = False
        self.stall_until_ns = 0
        self.overruns = 0
        self.late_cycles = 0
        # How late each cycle started after its deadline (ns), for the benchmark.
        self.lateness_ns: deque[int] = deque(maxlen=_LATENESS_WINDOW)
        self.programs_refused = 0
        self.lateness_peak_ns = 0  # the latest a cycle started, since start or reset-stats
        self.reactor = Reactor()
        self.ft300 = RigFt300Devices(
            RigFt300Config(
                host=config.host, serial_link=config.ft300_link, latency_timer_ms=config.ft300_latency_ms
            ),
            np.random.default_rng([config.seed, 11]),
        )
        try:
            self._bind()
            self.ft300.start()
        except BaseException:
            self.reactor.close()
            raise

    def _bind(self) -> None:
        c, host, cap = self.controller, self.config.host, _MAX_CONNECTIONS
        rtde_ctx = RtdeContext(c.state, c.version, c.rate_hz, InputOwners())
        # A replay rig is in local control: the arm follows its recorded trial, no client commands it.
        dash_ctx = DashboardContext(
            c.state,
            c.version,
            c.script.stop_program,
            c.clear_protective_stop,
            remote_control=self.replay is None,
        )
        self.rtde = self.reactor.listen(
            host, RTDE_PORT, lambda s, r: RtdeConnection(s, r, rtde_ctx), "rtde", max_connections=cap["rtde"]
        )
        self.dashboard = self.reactor.listen(
            host,
            DASHBOARD_PORT,
            lambda s, r: DashboardConnection(s, r, dash_ctx),
            "dashboard",
            max_connections=cap["dashboard"],
        )
        for port in SCRIPT_PORTS:
            self.reactor.listen(
                host,
                port,
                lambda s, r: ScriptConnection(s, r, self._on_program),
                f"script{port}",
                max_connections=cap["script"],
            )
        greeting = self.replay.greeting if self.replay is not None else None
        self.feed = FeedServer(self.reactor, host, FEED_PORT, max_connections=cap["feed"], greeting=greeting)
        handlers = self._fault_handlers()
        self.reactor.listen(
            host,
            FAULT_PORT,
            lambda s, r: FaultConnection(s, r, handlers),
            "faults",
            max_connections=cap["faults"],
        )

    def _on_program(self, program: str) -> None:
        if self.replay is not None:
            # Local control: a controller runs no program sent from outside (the arm is replaying).
            self.programs_refused += 1
            if self.programs_refused <= 5 or self.programs_refused % 1000 == 0:
                _log.warning(
                    "script port: replaying a trial (local control), program refused (%d so far)",
                    self.programs_refused,
                )
            return
        try:
            offset = parse_register_offset(program)
        except ValueError:  # thousands of digits: int() refuses them
            offset = -1
        if offset not in _REGISTER_OFFSETS:
            # The runtime indexes its registers from this offset: refuse it at the port.
            self.programs_refused += 1
            if self.programs_refused <= 5 or self.programs_refused % 1000 == 0:
                _log.warning(
                    "script port: a program whose register offset is not 0 or 24 refused (%d so far)",
                    self.programs_refused,
                )
            return
        self.controller.script.load(program)
        if self.config.capture_script is not None:
            self.config.capture_script.write_text(program)

    # -- faults ---------------------------------------------------------------------------

    def _fault_handlers(self) -> dict[str, Handler]:
        def drop(_args: list[str]) -> str:
            conns = self.rtde.live()
            for conn in list(conns):
                conn.close()
            return f"dropped {len(conns)}"

        def stall(args: list[str]) -> str:
            if len(args) != 1:
                raise ValueError("usage: stall SECONDS")
            seconds = float(args[0])
            if not (math.isfinite(seconds) and 0 <= seconds <= MAX_STALL_S):
                raise ValueError(f"a stall takes 0 to {MAX_STALL_S:g} seconds (got {args[0][:32]})")
            self.stall_until_ns = time.monotonic_ns() + int(seconds * 1e9)
            return f"stalled {seconds}"

        def pstop(_args: list[str]) -> str:
            self.controller.protective_stop("raised through the fault channel")
            return "protective stop"

        def clear(_args: list[str]) -> str:
            self.controller.clear_protective_stop()
            return "cleared"

        def reset(_args: list[str]) -> str:
            self.controller.reset()
            return "reset"

        def reset_stats(_args: list[str]) -> str:
            self.overruns = self.late_cycles = self.lateness_peak_ns = self.reactor.step_peak_ns = 0
            self.lateness_ns.clear()
            return "stats reset"

        return {
            "drop": drop,
            "stall": stall,
            "protective-stop": pstop,
            "clear": clear,
            "reset": reset,
            "reset-stats": reset_stats,
            "status": lambda _a: json.dumps(self.status()),
            "ping": lambda _a: "pong",
            "ft300": self.ft300.command,
        }

    def status(self) -> dict[str, object]:
        c = self.controller
        return {
            "host": self.config.host,
            "version": str(c.version),
            "rate_hz": c.rate_hz,
            "cycle": c.cycle,
            "runtime_state": int(c.state.runtime_state),
            "protective_stop": c.state.protective_stop,
            "programs_received": c.script.programs_received,
            "programs_refused": self.programs_refused,
            "program_bytes": len(c.script.program),
            "register_offset": c.script.offset,
            "motion_mode": c.motion.mode,
            "watchdog_hz": 1.0 / c.script.watchdog.timeout_s if c.script.watchdog else None,
            "watchdog_trips": c.script.watchdog_trips,
            "rtde_connections": len(self.rtde.live()),
            "dashboard_connections": len(self.dashboard.live()),
            "feed_clients": self.feed.client_count,
            "overruns": self.overruns,
            "late_cycles": self.late_cycles,
            "lateness_us": _percentiles_us(self.lateness_ns),
            "lateness_peak_us": self.lateness_peak_ns / 1000.0,
            "serve_step_peak_us": self.reactor.step_peak_ns / 1000.0,
            "connections": {lis.name: len(lis.connections) for lis in self.reactor.listeners},
            "queued_bytes": {lis.name: lis.queued_bytes() for lis in self.reactor.listeners},
            "refused_connections": sum(lis.refused for lis in self.reactor.listeners),
            "internal_errors": self.reactor.internal_errors,
            "ft300": self.ft300.status(),
            "replay": self.replay.status(time.monotonic_ns()) if self.replay is not None else None,
        }

    # -- loop -----------------------------------------------------------------------------

    def run(self) -> None:
        period_ns = round(1e9 / self.controller.rate_hz)
        t0 = time.monotonic_ns()
        end_ns = t0 + int(self.config.lifetime_s * 1e9)
        parent = self.config.parent_pid or os.getppid()
        next_housekeeping = t0
        cycle = 0
        while not self.stop_requested:
            deadline = t0 + cycle * period_ns
            self.reactor.serve_until(deadline, parse_budget_ns=period_ns // 2)
            now = time.monotonic_ns()
            # The peak is taken before any catch-up: how late the controller really was.
            self.lateness_peak_ns = max(self.lateness_peak_ns, now - deadline)
            behind = (now - deadline) // period_ns
            if behind > 0:
                self.late_cycles += 1
            if behind > _MAX_BURST_CYCLES:
                # Far behind: step the missed cycles without streaming, as a controller short
                # of CPU skips output packages; a little late, the next cycles just follow.
                self.overruns += 1
                for _ in range(min(int(behind), _MAX_CATCH_UP_CYCLES)):
                    self.controller.step(cycle)
                    cycle += 1
                deadline = t0 + cycle * period_ns
            self.lateness_ns.append(time.monotonic_ns() - deadline)
            self._cycle(cycle, deadline)
            cycle += 1
            if now >= next_housekeeping:
                next_housekeeping = now + _HOUSEKEEPING_NS
                if now >= end_ns:
                    _log.info("lifetime of %.0f s reached, stopping", self.config.lifetime_s)
                    break
                if os.getppid() != parent:
                    _log.info("parent process gone, stopping")
                    break

    def _cycle(self, cycle: int, stamp_ns: int) -> None:
        self.controller.step(cycle)
        if self.replay is not None:
            world = self._replay_cycle(self.replay, stamp_ns)
        else:
            world = self.world.state
            self.ft300.update(self.controller.motion.rot, self.controller.true_wrench)
        if stamp_ns >= self.stall_until_ns:
            state = self.controller.state
            for conn in self.rtde.live():
                self.reactor.guard(conn, conn.stream, state)  # type: ignore[attr-defined]
        self.feed.publish(stamp_ns, world, self.controller.state.timestamp_s)

    def _replay_cycle(self, replay: ReplayFeed, stamp_ns: int) -> WorldState:
        """The recorded trial's state at this cycle, into the controller's outputs and the feed."""
        if not replay.started:
            replay.start(stamp_ns)
        arm = replay.robot(stamp_ns)
        s = self.controller.state
        s.tcp_pose = s.target_tcp_pose = list(arm.tcp_pose)
        s.tcp_speed = s.target_tcp_speed = list(arm.tcp_speed)
        s.tcp_force = s.ft_raw_wrench = list(arm.tcp_force)
        # The wrist FT300 reads the recorded force (a trial's /ft/wrench is not replayed).
        self.ft300.update(rotvec_to_matrix(np.asarray(arm.tcp_pose[3:])), np.asarray(arm.tcp_force))
        for frame in replay.due_frames(stamp_ns):
            self.feed.send_all(encode_frame(frame))
        return replay.world_state(stamp_ns, arm)

    def close(self) -> None:
        self.ft300.stop()
        self.reactor.close()


def _percentiles_us(values_ns: deque[int]) -> dict[str, float]:
    """p50/p99/max (µs) of the recent cycle start lateness."""
    ordered = sorted(values_ns)
    if not ordered:
        return {}

    def pick(q: float) -> float:
        return ordered[min(len(ordered) - 1, int(q * len(ordered)))] / 1000.0

    return {"p50": pick(0.5), "p99": pick(0.99), "max": ordered[-1] / 1000.0}


def _prctl_setup() -> None:
    """Die with the parent (SIGTERM on its death) and wake closer to deadlines (timer slack)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        libc.prctl(_PR_SET_TIMERSLACK, _TIMER_SLACK_NS, 0, 0, 0)
    except (OSError, AttributeError):
        _log.debug("prctl unavailable; relying on the parent-pid poll")


def _parse(argv: list[str] | None) -> RigConfig:
    parser = argparse.ArgumentParser(prog="python -m sim.rig", description=__doc__.split("\n")[0])
    parser.add_argument("--host", default="127.0.0.1", help="loopback address to bind")
    parser.add_argument("--controller", choices=("cb3", "e-series"), default="cb3")
    parser.add_argument("--version", default="", help="controller version, e.g. 3.15.7.106331")
    parser.add_argument("--surface", choices=SURFACES, default="planar")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--lifetime-s", type=float, default=3600.0)
    parser.add_argument("--capture-script", type=Path, default=None,
                        help="write each uploaded program to this file")  # fmt: skip
    parser.add_argument("--parent-pid", type=int, default=0,
                        help="exit when this process is no longer the parent")  # fmt: skip
    parser.add_argument("--ft300-link", type=Path, default=None,
                        help="keep a symlink here to the emulated FT300's serial port")  # fmt: skip
    parser.add_argument("--ft300-latency-ms", type=float, default=16.0,
                        help="the emulated FTDI adapter's latency timer (ms; 16, its default)")  # fmt: skip
    parser.add_argument("--replay", type=Path, default=None,
                        help="serve this recorded trial instead of the world model")  # fmt: skip
    parser.add_argument("--loop", action="store_true", help="replay the trial again and again")
    parser.add_argument("--log-level", default="WARNING")
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")  # fmt: skip
    return RigConfig(
        host=args.host,
        generation=args.controller,
        version=args.version,
        surface=args.surface,
        seed=args.seed,
        lifetime_s=args.lifetime_s,
        capture_script=args.capture_script,
        parent_pid=args.parent_pid,
        ft300_link=args.ft300_link,
        ft300_latency_ms=args.ft300_latency_ms,
        replay=args.replay,
        loop=args.loop,
    )


def main(argv: list[str] | None = None) -> int:
    _prctl_setup()
    try:
        config = _parse(argv)
    except (SimConfigError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        rig = Rig(config)
    except SimError as exc:  # a trial it cannot replay
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(
            f"error: cannot bind the rig's ports {ALL_PORTS} on {config.host}: {exc}. "
            "Another rig (or a robot emulator) may be using this address; pick another "
            "127.0.0.x.",
            file=sys.stderr,
        )
        return 3

    def _on_signal(_signum: int, _frame: FrameType | None) -> None:
        rig.stop_requested = True

    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    # The loop allocates little that lives long: freeze start-up objects, collect rarely
    # (a full collection mid-cycle costs milliseconds of jitter).
    gc.collect()
    gc.freeze()
    gc.set_threshold(50_000, 20, 1000)
    print(f"READY {config.host} {' '.join(str(p) for p in ALL_PORTS)}", flush=True)
    try:
        rig.run()
    finally:
        rig.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
