"""Benchmark the simulated rig: process CPU and RTDE stream jitter.

    .venv/bin/python -m bench.sim [--seconds 3] [--repeats 3]

Cases, each a fresh rig with ur-rtde's RTDEReceiveInterface (default 57/58-variable recipe)
and a raw-socket RTDE client (timestamp + TCP pose at the controller rate) connected:

* ``baseline``: CB3, 125 Hz, the arm idle in free space;
* ``e-series``: 500 Hz, the arm idle in free space;
* ``e-series contact``: 500 Hz, the fingertip pressed 1.5 mm into the plane (the contact
  model runs every cycle);
* ``e-series replay``: 500 Hz, the rig replaying a 3 s trial recorded first with
  ``slipkit record --sim`` (``--loop``: the arm's recorded state interpolated every cycle
  instead of the world model; no feed client, so no frames are sent).

CPU is the rig process's user+system time over wall time (from /proc/PID/stat); jitter is the
error of each inter-arrival interval at the raw client against the controller period; "rig late"
is how long after its absolute deadline each cycle started, as the rig itself measured it (the
fault channel's ``status``). Each figure is the median over the repeats; ratios are against the
baseline of the same run. Other load on the machine shows up directly in the p99 figures.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rtde_control
import rtde_receive

from bench._report import percentile, report
from sim.controller.controller import Generation
from sim.controller.rtde_client import RawRtdeClient
from sim.launcher import SimRig, SimRigConfig


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    ticks = int(fields[11]) + int(fields[12])
    return ticks / os.sysconf("SC_CLK_TCK")


@dataclass(frozen=True)
class Result:
    name: str
    rate_hz: float
    cpu_fraction: float
    jitter_p50_us: float
    jitter_p99_us: float
    late_p50_us: float
    late_p99_us: float
    packages: int


def _press_into_surface(host: str) -> None:
    control = rtde_control.RTDEControlInterface(host)
    control.moveL([0.40, -0.30, 0.2 - 0.0015, np.pi, 0.0, 0.0], 0.25, 1.2)
    control.stopScript()
    control.disconnect()


def _recorded_trial(out: Path) -> Path:
    """A short trial from the simulated rig, for the replay case."""
    command = [
        sys.executable,
        "-m",
        "slipkit",
        "record",
        str(out),
        "--sim",
        "--duration",
        "3",
        "--trial",
        "src",
    ]
    subprocess.run(command, check=True, capture_output=True, timeout=120)
    return out / "src.mcap"


def measure(
    name: str,
    controller: Generation,
    *,
    contact: bool,
    seconds: float,
    repeats: int,
    replay: Path | None = None,
) -> Result:
    with SimRig(SimRigConfig(controller=controller, replay=replay, loop=replay is not None)) as rig:
        assert rig.pid is not None
        if contact:
            _press_into_surface(rig.robot_host)
        receive = rtde_receive.RTDEReceiveInterface(rig.robot_host)
        rate_hz = 500.0 if controller == "e-series" else 125.0
        period_ns = 1e9 / rate_hz
        cpu, p50, p99, counts, late50, late99 = [], [], [], [], [], []
        with RawRtdeClient(rig.robot_host) as raw:
            raw.negotiate()
            raw.setup_outputs(["timestamp", "actual_TCP_pose"], rate_hz)
            raw.start()
            warm_end = time.monotonic() + 0.5
            while time.monotonic() < warm_end:
                raw.receive()
            for _ in range(repeats):
                arrivals: list[int] = []
                cpu0, wall0 = cpu_seconds(rig.pid), time.monotonic()
                end = wall0 + seconds
                while time.monotonic() < end:
                    raw.receive()
                    arrivals.append(time.monotonic_ns())
                cpu.append((cpu_seconds(rig.pid) - cpu0) / (time.monotonic() - wall0))
                errors = np.abs(np.diff(np.array(arrivals)) - period_ns) / 1000.0
                p50.append(percentile(errors.tolist(), 50))
                p99.append(percentile(errors.tolist(), 99))
                counts.append(len(arrivals))
                lateness = rig.faults.status()["lateness_us"]
                late50.append(lateness["p50"])
                late99.append(lateness["p99"])
        receive.disconnect()
    med = statistics.median
    return Result(name, rate_hz, med(cpu), med(p50), med(p99), med(late50), med(late99),
                  int(med(counts)))  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="window per repeat (s)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    kw = {"seconds": args.seconds, "repeats": args.repeats}
    with tempfile.TemporaryDirectory(prefix="bench-sim-") as tmp:
        trial = _recorded_trial(Path(tmp))
        results = [
            measure("baseline cb3 idle", "cb3", contact=False, **kw),
            measure("e-series idle", "e-series", contact=False, **kw),
            measure("e-series contact", "e-series", contact=True, **kw),
            measure("e-series replay", "e-series", contact=False, replay=trial, **kw),
        ]
    base, idle, contact, replayed = results
    figures: dict[str, float | int | str] = {}
    for r in results:
        figures[f"{r.name}: rig CPU % of a core"] = round(100 * r.cpu_fraction, 2)
        figures[f"{r.name}: stream jitter p50 us"] = round(r.jitter_p50_us, 1)
        figures[f"{r.name}: stream jitter p99 us"] = round(r.jitter_p99_us, 1)
        figures[f"{r.name}: cycle lateness p50 us"] = round(r.late_p50_us, 1)
        figures[f"{r.name}: cycle lateness p99 us"] = round(r.late_p99_us, 1)
        figures[f"{r.name}: packages per window"] = r.packages
    figures["e-series idle / baseline CPU"] = round(idle.cpu_fraction / base.cpu_fraction, 2)
    figures["e-series replay / e-series idle CPU"] = round(replayed.cpu_fraction / idle.cpu_fraction, 2)
    figures["1-min load average (2 CPUs is busy at 2)"] = round(os.getloadavg()[0], 2)
    figures["repeats x window s"] = f"{args.repeats} x {args.seconds:g}"
    report(
        "sim",
        figures,
        ratio=(
            "e-series 500 Hz in contact CPU / CB3 125 Hz idle CPU",
            contact.cpu_fraction / base.cpu_fraction,
        ),
        targets={
            f"{contact.name}: rig CPU % of a core": "<= 30",
            f"{contact.name}: stream jitter p99 us": "<= 1000 on an idle machine",
        },
    )


if __name__ == "__main__":
    main()
