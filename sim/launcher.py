"""Start and stop the simulated rig process from Python (tests, `slipkit record --sim`, CLI).

::

    with SimRig(SimRigConfig(controller="e-series", surface="sphere")) as rig:
        receive = rtde_receive.RTDEReceiveInterface(rig.robot_host)
        with FeedClient(*rig.feed_address) as feed: ...
        rig.faults.protective_stop()

The rig runs in its own process (`python -m sim.rig`, ur-rtde's constructors hold the GIL), in
its own process group, on a loopback address of its own: ur-rtde hard-codes its ports, so side
by side rigs need distinct 127.0.0.x (`find_free_host`). Leaving the context stops it (SIGTERM,
then SIGKILL); the process also exits when its parent dies and after ``lifetime_s``.
"""

from __future__ import annotations

import contextlib
import math
import os
import random
import selectors
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Self

from schemas.closing import ClosesOnExit
from sim.controller.controller import Generation
from sim.controller.faults import FaultClient
from sim.errors import SimConfigError, SimStartError
from sim.feed import FEED_PORT, FeedClient
from sim.rig import ALL_PORTS, MAX_SEED, require_loopback
from sim.rig_ft300 import SIM_FT300_TOOL, Ft300Tool
from sim.rig_ft300_devices import FT300_URCAP_PORT
from sim.world_geometry import SURFACES

_EXIT_BIND_FAILED = 3
_STDERR_TAIL_CHARS = 2000
_BIND_RETRIES = 8
_HOST_SPREAD = 48  # where find_free_host starts looking: 127.0.0.2 .. .49 by default


def _address_free(host: str, ports: tuple[int, ...]) -> bool:
    sockets: list[socket.socket] = []
    try:
        for port in ports:
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            sockets.append(sock)
            sock.bind((host, port))  # no SO_REUSEADDR: lingering connections count as busy
        return True
    except OSError:
        return False
    finally:
        for sock in sockets:
            sock.close()


def find_free_host(first: int = 2, last: int = 254, *, skip: tuple[str, ...] = ()) -> str:
    """A 127.0.0.x (first <= x <= last) where every rig port is free.

    The scan starts at a random one of the range's first `_HOST_SPREAD` addresses and wraps:
    processes starting rigs at once (two test runs, side-by-side recordings) would otherwise all
    race for the lowest free address, and the losers again for the next one.
    """
    span = last - first + 1
    start = random.randrange(min(span, _HOST_SPREAD)) if span > 0 else 0
    for i in range(span):
        host = f"127.0.0.{first + (start + i) % span}"
        if host not in skip and _address_free(host, ALL_PORTS):
            return host
    raise SimStartError(
        f"No free loopback address between 127.0.0.{first} and 127.0.0.{last} has ports "
        f"{', '.join(map(str, ALL_PORTS))} free; stop other rigs first."
    )


@dataclass(frozen=True, kw_only=True)
class SimRigConfig:
    """How to start the rig. ``host=None`` picks a free 127.0.0.x (see `find_free_host`). ``replay``
    serves a recorded trial instead of the world model (docs/hardware.md §7)."""

    host: str | None = None
    controller: Generation = "cb3"
    version: str = ""
    surface: str = "planar"
    seed: int = 0
    lifetime_s: float = 3600.0
    start_timeout_s: float = 20.0
    capture_script: Path | None = None
    log_level: str = "WARNING"
    ft300_latency_ms: float = 16.0  # the emulated FTDI adapter's latency timer (its default)
    replay: Path | None = None  # serve this recorded trial instead of the world model
    loop: bool = False  # with `replay`: start it again after its end (else hold its last state)

    def __post_init__(self) -> None:
        if self.host is not None:
            object.__setattr__(self, "host", require_loopback(self.host))
        if self.controller not in ("cb3", "e-series"):
            raise SimStartError(f"Controller {self.controller!r} is not one of cb3, e-series.")
        if self.surface not in SURFACES:
            raise SimStartError(f"Surface {self.surface!r} is not one of {', '.join(SURFACES)}.")
        if not math.isfinite(self.lifetime_s) or self.lifetime_s <= 0:
            raise SimConfigError(
                f"The rig's lifetime must be a finite, positive number of seconds (got {self.lifetime_s})."
            )
        if not math.isfinite(self.start_timeout_s) or self.start_timeout_s <= 0:
            raise SimConfigError(
                f"The rig's start timeout must be a finite, positive number of seconds "
                f"(got {self.start_timeout_s})."
            )
        if not 0 <= self.seed <= MAX_SEED:
            raise SimConfigError(f"The world seed must be between 0 and {MAX_SEED} (got {self.seed}).")
        if not (math.isfinite(self.ft300_latency_ms) and 1 <= self.ft300_latency_ms <= 255):
            raise SimConfigError(
                f"The FT300 adapter's latency timer takes 1 to 255 ms (got {self.ft300_latency_ms})."
            )


def _kill_group(process: subprocess.Popen[bytes]) -> None:
    if process.poll() is None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=5)


class SimRig(ClosesOnExit):
    """A running rig process; a context manager."""

    def __init__(self, config: SimRigConfig | None = None) -> None:
        self.config = config or SimRigConfig()
        self.host = ""
        self.exit_code: int | None = None
        self._process: subprocess.Popen[bytes] | None = None
        self._stderr: IO[bytes] | None = None
        self._finalizer: weakref.finalize[[subprocess.Popen[bytes]], SimRig] | None = None
        self._ft300_dir: Path | None = None  # private, holds the serial symlink; removed at stop

    # -- addresses ------------------------------------------------------------------------

    @property
    def robot_host(self) -> str:
        """The address for ur-rtde (``RTDEReceiveInterface(rig.robot_host)``)."""
        return self.host

    @property
    def robot_url(self) -> str:
        return f"ur://{self.host}"

    @property
    def feed_address(self) -> tuple[str, int]:
        return self.host, FEED_PORT

    @property
    def takktile_url(self) -> str:
        return f"takktile://sim?feed={self.host}:{FEED_PORT}"

    @property
    def ft300_urcap_address(self) -> tuple[str, int]:
        """Where the emulated Robotiq URCap serves the FT300 stream, as on a UR controller."""
        return self.host, FT300_URCAP_PORT

    @property
    def ft300_serial_port(self) -> str:
        """The FT300's serial port (a symlink that follows the pty across unplug/replug)."""
        return str(self._ft300_link()) if self._ft300_dir is not None else ""

    @property
    def ft300_tool(self) -> Ft300Tool:
        """The true mounting of the simulated FT300 (mass, centre of mass, fingertip offset)."""
        return SIM_FT300_TOOL

    def _ft300_link(self) -> Path:
        assert self._ft300_dir is not None
        return self._ft300_dir / "ttyFT300"

    @property
    def faults(self) -> FaultClient:
        return FaultClient(self.host)

    @property
    def pid(self) -> int | None:
        return self._process.pid if self._process is not None else None

    def wait(self, timeout_s: float) -> int | None:
        """Wait for the rig to exit by itself; its exit code, or None if still running."""
        if self._process is None:
            return self.exit_code
        try:
            return self._process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    @property
    def alive(self) -> bool:
        return self._process is not None and self._process.poll() is None

    def feed(self) -> FeedClient:
        """A (not yet connected) client of this rig's world feed."""
        return FeedClient(*self.feed_address)

    def replay_status(self) -> dict[str, Any] | None:
        """Where a replay rig is in its trial (`finished` once a replay without loop is over);
        None for a live rig."""
        replay = self.faults.status().get("replay")
        return replay if isinstance(replay, dict) else None

    # -- lifecycle ------------------------------------------------------------------------

    def start(self) -> Self:
        """Spawn the rig and wait until all its ports accept connections."""
        if self._process is not None:
            return self
        if self.config.replay is not None:
            from sim.replay_trial import RecordedTrial  # polars: only a replay needs it

            RecordedTrial.load(self.config.replay)  # a trial it cannot serve: refused here, readably
        tried: list[str] = []
        self._ft300_dir = Path(tempfile.mkdtemp(prefix="slipkit-ft300-"))
        for _attempt in range(_BIND_RETRIES):
            host = self.config.host or find_free_host(skip=tuple(tried))
            tried.append(host)
            code = self._spawn(host)
            if code is None:
                return self
            if code != _EXIT_BIND_FAILED or self.config.host is not None:
                break
        message = self._failure_message("exited during start-up")
        self.stop()
        raise SimStartError(message)

    def _command(self, host: str) -> list[str]:
        cfg = self.config
        cmd = [sys.executable, "-m", "sim.rig", "--host", host, "--controller", cfg.controller,
               "--surface", cfg.surface, "--seed", str(cfg.seed),
               "--lifetime-s", str(cfg.lifetime_s), "--log-level", cfg.log_level,
               "--parent-pid", str(os.getpid()),
               "--ft300-link", str(self._ft300_link()),
               "--ft300-latency-ms", str(cfg.ft300_latency_ms)]  # fmt: skip
        if cfg.version:
            cmd += ["--version", cfg.version]
        if cfg.capture_script is not None:
            cmd += ["--capture-script", str(cfg.capture_script)]
        if cfg.replay is not None:
            cmd += ["--replay", str(cfg.replay.resolve())] + (["--loop"] if cfg.loop else [])
        return cmd

    def _spawn(self, host: str) -> int | None:
        """Start on `host`; None when ready, else the exit code of a process that died."""
        self.host = host
        self._close_stderr()
        if self._finalizer is not None:
            self._finalizer.detach()  # a previous attempt's process has exited
        # Kept open for the rig's lifetime (its stderr), closed in stop().
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115
        root = str(Path(__file__).resolve().parents[1])
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
        process = subprocess.Popen(
            self._command(host), stdout=subprocess.PIPE, stderr=self._stderr,
            stdin=subprocess.DEVNULL, env=env, start_new_session=True,
        )  # fmt: skip
        self._process = process
        self._finalizer = weakref.finalize(self, _kill_group, process)
        if self._wait_ready(process):
            return None
        # stdout closes a moment before the process exits: wait briefly for its exit code
        # (3 = ports taken, retried on another address).
        try:
            code: int | None = process.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            code = None
        if code is None:
            _kill_group(process)
            message = self._failure_message(
                f"did not become ready within {self.config.start_timeout_s:.0f} s"
            )
            self.stop()
            raise SimStartError(message)
        return code

    def _wait_ready(self, process: subprocess.Popen[bytes]) -> bool:
        assert process.stdout is not None
        deadline = time.monotonic() + self.config.start_timeout_s
        with selectors.DefaultSelector() as sel:
            sel.register(process.stdout, selectors.EVENT_READ)
            line = b""
            while time.monotonic() < deadline and not line.endswith(b"\n"):
                if not sel.select(timeout=max(deadline - time.monotonic(), 0.0)):
                    continue
                chunk = os.read(process.stdout.fileno(), 4096)
                if not chunk:
                    return False
                line += chunk
        if not line.startswith(b"READY"):
            return False
        return self._ports_accept(deadline)

    def _ports_accept(self, deadline: float) -> bool:
        for port in ALL_PORTS:
            while True:
                try:
                    with socket.create_connection((self.host, port), timeout=1.0):
                        break
                except OSError:
                    if time.monotonic() > deadline or not self.alive:
                        return False
                    time.sleep(0.02)
        return True

    def _stderr_tail(self) -> str:
        if self._stderr is None:
            return ""
        self._stderr.seek(0)
        return self._stderr.read().decode("utf-8", "replace")[-_STDERR_TAIL_CHARS:].strip()

    def _failure_message(self, what: str) -> str:
        code = self._process.poll() if self._process is not None else None
        tail = self._stderr_tail() or "(no output)"
        return f"The simulated rig on {self.host} {what} (exit code {code}). Its stderr ends with:\n{tail}"

    def stop(self, timeout_s: float = 5.0) -> None:
        """SIGTERM, then SIGKILL after `timeout_s`; safe to call twice."""
        process, self._process = self._process, None
        if process is not None:
            if process.poll() is None:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(process.pid, signal.SIGTERM)
                try:
                    process.wait(timeout=timeout_s)
                except subprocess.TimeoutExpired:
                    _kill_group(process)
            self.exit_code = process.returncode
            if process.stdout is not None:
                process.stdout.close()
        if self._finalizer is not None:
            self._finalizer.detach()
            self._finalizer = None
        self._close_stderr()
        if self._ft300_dir is not None:
            shutil.rmtree(self._ft300_dir, ignore_errors=True)
            self._ft300_dir = None

    def _close_stderr(self) -> None:
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None

    def close(self) -> None:
        """`stop()` with its default timeout: what leaving a `with` block does."""
        self.stop()

    def __enter__(self) -> Self:
        return self.start()
