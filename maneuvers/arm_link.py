"""The arm driven from a child process that the CLI supervises: ur-rtde's crashes stay there.

ur-rtde's control interface reconnects from inside its own receive thread after 2.5 s without
data, and that reconnect has killed the process with SIGSEGV (docs/hardware.md §6). An
`ArmLink` keeps every ur-rtde object in a child process (a fresh interpreter, ``python -m
maneuvers.arm_link``: it inherits no threads and never re-imports the caller's main module) and
forwards the `Arm` calls over a socket pair. Three independent ways stop the arm:

* the child dies (a crash, SIGKILL): the parent's next call fails, the maneuver ends as a lost
  connection, and the parent stops the program through the dashboard server, a socket of its own;
* the parent dies (SIGKILL, SIGSEGV, a crash): the pipe closes, and the child stops the arm
  (speedStop, then the dashboard's ``stop``) before it exits;
* both die, or either hangs: the controller's RTDE watchdog, armed before every maneuver, stops
  the program 1/`watchdog_hz` s (0.1 s) after the last command or kick (`maneuvers.arm.UrArm`).
  The child kicks it while the parent keeps talking; a parent silent for `parent_grace_s` (a
  loaded machine starves a busy Python process for 100 ms and more) gets no more kicks, so the
  program stops then too — between trials as well, where `prepare()` starts it again.

The child ignores SIGINT, SIGTERM and SIGHUP: a Ctrl-C reaches the whole process group, and the
parent, not the child, decides how a maneuver ends (it stops and retracts).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from maneuvers.arm import ArmState, UrArm, dashboard_stop
from maneuvers.errors import ArmConnectionError
from schemas.closing import ConnectsOnEnter

_log = logging.getLogger(__name__)

_NICE = -10
#: The arm process's watchdog: the controller stops the program 0.1 s after the child's last write.
LINK_WATCHDOG_HZ = 10.0
_ORPHAN_LIFETIME_S = 5  # how long stopping the arm may take once the parent is gone
#: The calls the child answers (the `Arm` protocol less `halt`, which never needs the child).
_FORWARDED = frozenset(
    {"read", "read_new", "speed", "stop", "move", "stop_move", "zero_force_sensor", "prepare"}
)


@dataclass(frozen=True, kw_only=True)
class ArmLinkConfig:
    """Where the arm is and how long the parent waits for the child."""

    host: str
    frequency_hz: float = 125.0
    watchdog_hz: float = LINK_WATCHDOG_HZ  # the program stops 0.1 s after the child goes quiet
    parent_grace_s: float = 0.5  # the child kicks the watchdog this long after the parent's last call
    connect_timeout_s: float = 30.0  # start the child, connect, upload the program
    call_timeout_s: float = 1.0  # a reply later than this means the link is lost
    prepare_timeout_s: float = 8.0  # prepare() may upload the program again
    emergency_decel_mps2: float = 10.0  # the child's stop when the parent is gone

    def __post_init__(self) -> None:
        for name in ("connect_timeout_s", "call_timeout_s", "prepare_timeout_s", "emergency_decel_mps2",
                     "parent_grace_s"):  # fmt: skip
            value = getattr(self, name)
            if not value > 0:
                raise ArmConnectionError(f"arm link {name} must be positive, got {value!r}.")


class ArmLink(ConnectsOnEnter):
    """An `Arm` (and a campaign's `ConnectedArm`) whose ur-rtde client runs in a child process.
    The constructor does no I/O; `connect()` starts the child and waits for it to connect."""

    def __init__(self, config: ArmLinkConfig) -> None:
        self.config = config
        self._process: subprocess.Popen[bytes] | None = None
        self._conn: Connection | None = None
        self._seq = 0  # numbers each call: a reply to an abandoned call never answers the next

    @property
    def pid(self) -> int | None:
        """The child's process id while it runs (tests kill it to prove the arm stops)."""
        return self._process.pid if self._process is not None else None

    def connect(self) -> None:
        if self._conn is not None:
            return
        ours, theirs = socket.socketpair()
        command = [
            sys.executable,
            "-m",
            "maneuvers.arm_link",
            "--fd",
            str(theirs.fileno()),
            "--parent",
            str(os.getpid()),
            "--config",
            json.dumps(dataclasses.asdict(self.config)),
        ]
        try:
            process = subprocess.Popen(command, pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL)
        except OSError as exc:
            ours.close()
            raise ArmConnectionError(f"Could not start the arm process: {exc}.") from exc
        finally:
            theirs.close()  # only the child holds its end: its death is an EOF here
        self._process, self._conn = process, Connection(ours.detach())
        try:
            self._reply("connect", self.config.connect_timeout_s)
        except ArmConnectionError:
            self._end_child()
            raise
        _log.info("arm link process %d connected to %s", process.pid, self.config.host)

    # -- calls ---------------------------------------------------------------------------

    def _call(self, method: str, *args: Any, timeout_s: float | None = None) -> Any:
        conn = self._conn
        if conn is None:
            raise ArmConnectionError(f"The arm at {self.config.host} is not connected; call connect() first.")
        self._seq += 1
        try:
            conn.send((self._seq, method, args))
        except (OSError, ValueError) as exc:
            # A broken pipe is the child gone (killed, crashed): say how it ended when it has.
            note = self._exit_note()
            why = f"the arm process ended{note}" if note else f"sending {method} failed: {exc}"
            raise self._lost(why) from exc
        return self._reply(method, timeout_s if timeout_s is not None else self.config.call_timeout_s)

    def _reply(self, method: str, timeout_s: float) -> Any:
        """The reply to call number `self._seq` (replies to earlier calls, abandoned when an
        exception such as Ctrl-C cut them short, are skipped)."""
        conn = self._conn
        assert conn is not None
        deadline_ns = time.monotonic_ns() + int(timeout_s * 1e9)
        while True:
            try:
                if not conn.poll(max(0.0, (deadline_ns - time.monotonic_ns()) * 1e-9)):
                    raise self._lost(f"no answer to {method} within {timeout_s:g} s")
                seq, kind, value = conn.recv()
            except (EOFError, OSError) as exc:
                raise self._lost(f"the arm process ended{self._exit_note()}") from exc
            if seq == self._seq:
                break
        if kind == "error":
            raise ArmConnectionError(str(value))
        return value

    def _exit_note(self) -> str:
        process = self._process
        if process is None:
            return ""
        try:
            code = process.wait(0.2)
        except subprocess.TimeoutExpired:
            return ""
        return f" (killed by signal {-code})" if code < 0 else f" (exit code {code})"

    def _lost(self, why: str) -> ArmConnectionError:
        """The child is gone or hung: end it, so no ur-rtde session outlives the link."""
        message = f"The link to the arm at {self.config.host} was lost: {why}."
        _log.error("%s", message)
        self._end_child()
        return ArmConnectionError(message)

    def read(self) -> ArmState:
        state: ArmState = self._call("read")
        return state

    def read_new(self, previous_controller_s: float | None, until_ns: int, poll_s: float) -> ArmState:
        wait_s = max(0.0, (until_ns - time.monotonic_ns()) * 1e-9)
        state: ArmState = self._call(
            "read_new", previous_controller_s, until_ns, poll_s, timeout_s=wait_s + self.config.call_timeout_s
        )
        return state

    def speed(self, twist: Sequence[float], accel_mps2: float) -> bool:
        return bool(self._call("speed", [float(v) for v in twist], float(accel_mps2)))

    def stop(self, decel_mps2: float) -> bool:
        return bool(self._call("stop", float(decel_mps2)))

    def move(self, pose: Sequence[float], speed_mps: float, accel_mps2: float) -> bool:
        return bool(self._call("move", [float(v) for v in pose], float(speed_mps), float(accel_mps2)))

    def stop_move(self, decel_mps2: float) -> None:
        self._call("stop_move", float(decel_mps2))

    def zero_force_sensor(self) -> bool:
        return bool(self._call("zero_force_sensor"))

    def prepare(self) -> None:
        self._call("prepare", timeout_s=self.config.prepare_timeout_s)

    def halt(self) -> bool:
        """The dashboard's ``stop`` from this process: works whatever became of the child."""
        return dashboard_stop(self.config.host, self.config.call_timeout_s)

    # -- the end -------------------------------------------------------------------------

    def close(self) -> None:
        """Stop the control program, disconnect and end the child (idempotent)."""
        if self._conn is None:
            return
        try:
            self._call("close", timeout_s=self.config.call_timeout_s + 3.0)
        except ArmConnectionError as exc:
            _log.warning("closing the arm link: %s", exc)
        self._end_child()

    def _end_child(self) -> None:
        conn, process = self._conn, self._process
        self._conn = self._process = None
        if conn is not None:
            conn.close()
        if process is not None:
            try:
                process.wait(2.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(2.0)


def serve_arm(conn: Connection, config: ArmLinkConfig, parent_pid: int) -> None:
    """The child: connect, answer the parent's calls, and stop the arm if the parent goes."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)  # the parent decides how a maneuver ends
    try:  # keep the watchdog fed on a busy machine (needs CAP_SYS_NICE; else the default)
        os.nice(_NICE)
    except OSError:
        _log.debug("could not raise the arm process's priority")
    arm = UrArm(config.host, frequency_hz=config.frequency_hz, watchdog_hz=config.watchdog_hz)
    try:
        arm.connect()
    except ArmConnectionError as exc:
        with contextlib.suppress(OSError):
            conn.send((0, "error", str(exc)))
        return
    try:
        conn.send((0, "ok", None))
    except OSError:  # the parent went while we connected
        _emergency_stop(arm, config)
        arm.close()
        return
    clean = False
    try:
        clean = _answer(conn, arm, config, parent_pid)
    finally:
        if not clean:
            _emergency_stop(arm, config)
        arm.close()


def _answer(conn: Connection, arm: UrArm, config: ArmLinkConfig, parent_pid: int) -> bool:
    """Serve until the parent says close (True) or is gone (False)."""
    kick_every_s = 0.25 / config.watchdog_hz
    last_call_ns = time.monotonic_ns()
    while True:
        if not conn.poll(kick_every_s):
            if os.getppid() != parent_pid:
                return False
            if time.monotonic_ns() - last_call_ns < config.parent_grace_s * 1e9:
                try:
                    arm.kick()
                except (RuntimeError, ArmConnectionError) as exc:
                    _log.warning("kicking the watchdog failed: %s", exc)
            continue
        try:
            seq, method, args = conn.recv()
        except (EOFError, OSError):
            return False
        last_call_ns = time.monotonic_ns()
        if method == "close":
            conn.send((seq, "ok", None))
            return True
        if method not in _FORWARDED:
            conn.send((seq, "error", f"unknown arm call {method!r}"))
            continue
        try:
            reply = (seq, "ok", getattr(arm, method)(*args))
        except (RuntimeError, ArmConnectionError) as exc:
            reply = (seq, "error", f"{method} failed: {exc}")
        try:
            conn.send(reply)
        except OSError:
            return False


def _emergency_stop(arm: UrArm, config: ArmLinkConfig) -> None:
    # ur-rtde blocks (holding the GIL) when the controller is gone too: SIGALRM's default action
    # ends this process however stuck it is, so it never outlives its parent by long.
    signal.alarm(_ORPHAN_LIFETIME_S)
    _log.error("the process driving the arm is gone: stopping the arm")
    try:
        arm.stop(config.emergency_decel_mps2)
    except (RuntimeError, ArmConnectionError) as exc:
        _log.error("speedStop failed: %s", exc)
    arm.halt()


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m maneuvers.arm_link --fd N --parent PID --config JSON`` (started by `ArmLink`)."""
    parser = argparse.ArgumentParser(description="slipkit's arm process (started by the CLI).")
    parser.add_argument("--fd", type=int, required=True)
    parser.add_argument("--parent", type=int, required=True)
    parser.add_argument("--config", required=True)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="arm process: %(message)s")
    config = ArmLinkConfig(**json.loads(args.config))
    serve_arm(Connection(args.fd), config, args.parent)


if __name__ == "__main__":
    main()
