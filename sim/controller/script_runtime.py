"""ur-rtde's uploaded control script, re-implemented natively (docs/hardware.md §6).

The uploaded text is not interpreted: on a complete program the runtime parses the register
offset, starts "playing" and then, every controller cycle, does what the script's main loop does:
read ``input_int_register_0`` (the command), execute it, and answer through
``output_int_register_0`` (1 ready, 2 done), ``_1`` (integer results) and ``_2`` (async progress).
A synchronous move keeps the loop busy until it finishes, as the script's blocking call does.

The RTDE watchdog (``setWatchdog``, command 35) is the controller's, not the script's: once set,
``rtde_set_watchdog("input_int_register_<offset>", f, "stop")`` stops the program when no data
package has written that register for 1/f s, whatever happened to the client (UR script manual,
``rtde_set_watchdog``: "All watchdogs are removed on program stop"). Without it a vanished client
leaves the last speedL running: inputs keep their last values (RTDE guide).
"""

from __future__ import annotations

import logging
import re
import time
from collections.abc import Callable

import numpy as np

from sim.controller.commands import DONE, READY, REALTIME, Cmd
from sim.controller.motion import MotionModel
from sim.controller.state import ControllerState, RuntimeState

_log = logging.getLogger(__name__)

_OFFSET = re.compile(r"global\s+reg_offset_int\s*=\s*(?:#[^\n]*\n\s*)?(\d+)")
_START_DELAY_S = 0.05
# Async progress word in output_int_register_2: bits 24-30 operation id, 16-22 write counter,
# bit 15 running, bits 0-14 progress.
_ASYNC_RUNNING_BIT = 1 << 15
_ASYNC_PROGRESS_MASK = 0x7FFF


def parse_register_offset(program: str) -> int:
    """The register offset injected into the uploaded script (0, or 24 with upper range)."""
    match = _OFFSET.search(program)
    return int(match[1]) if match else 0


class AsyncProgress:
    """The ``output_int_register_2`` word: bits 24-30 operation id, 16-22 write counter,
    bit 15 running, bits 0-14 progress. Starting an operation bumps the id."""

    def __init__(self) -> None:
        self.op_id = 0
        self.writes = 0

    def word(self, value: int) -> int:
        """Encode one write: value 0 = started, > 0 = progress, < 0 = finished."""
        self.writes = (self.writes + 1) & 0x7F
        if value == 0:
            self.op_id = (self.op_id + 1) & 0x7F
        word = (self.writes << 16) | (self.op_id << 24)
        if value >= 0:
            word |= min(value, _ASYNC_PROGRESS_MASK) | _ASYNC_RUNNING_BIT
        return word


class ScriptFaultError(Exception):
    """What a URScript runtime error is to the emulated program: it stops."""


class RtdeWatchdog:
    """``rtde_set_watchdog(variable, min_frequency, "stop")``: trips after 1/f s without a write.

    Quiet time is host time since the server applied the last write: a real controller never
    falls behind, but this process can be starved on a loaded machine and then steps its missed
    cycles in a burst; counting those cycles would trip on a client that did send in time.
    """

    def __init__(self, variable: str, min_frequency_hz: float, writes: int, now_ns: int) -> None:
        self.variable = variable
        self.timeout_s = 1.0 / min_frequency_hz
        self._writes = writes
        self._last_write_ns = now_ns

    def tripped(self, writes: int, now_ns: int) -> bool:
        """Has the variable been quiet for longer than the timeout?"""
        if writes != self._writes:
            self._writes = writes
            self._last_write_ns = now_ns
            return False
        return (now_ns - self._last_write_ns) * 1e-9 > self.timeout_s


class ScriptRuntime:
    """The running ``rtde_control`` program's register protocol."""

    def __init__(
        self,
        state: ControllerState,
        motion: MotionModel,
        *,
        zero_ft: Callable[[], None],
        clock_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.state = state
        self._clock_ns = clock_ns
        self.motion = motion
        self._zero_ft = zero_ft
        self.offset = 0
        self.program = ""
        self.programs_received = 0
        self._start_in_s: float | None = None
        self._executing = False
        self._busy: Callable[[], bool] | None = None
        self._progress = AsyncProgress()
        self._async_running = False
        self.watchdog: RtdeWatchdog | None = None
        self.watchdog_trips = 0

    # -- program lifecycle ----------------------------------------------------------------

    def load(self, program: str) -> None:
        """A program arrived on 30003: stop the running one and start this one shortly."""
        self.programs_received += 1
        if self.state.runtime_state == RuntimeState.PLAYING:
            self.stop_program()
        self.program = program
        self.offset = parse_register_offset(program)
        self._start_in_s = _START_DELAY_S
        _log.info("control script received (%d bytes, register offset %d)", len(program),
                  self.offset)  # fmt: skip

    def stop_program(self) -> None:
        """Dashboard ``stop`` or the stop-script command: runtime goes to STOPPED."""
        self._start_in_s = None
        if self.state.runtime_state in (RuntimeState.PLAYING, RuntimeState.PAUSED):
            self.motion.force_mode_stop()
            self.motion.stop(self.motion.config.protective_decel_m_s2)
        self.state.runtime_state = RuntimeState.STOPPED
        self._executing = False
        self._busy = None
        self._async_running = False
        self.watchdog = None  # all watchdogs are removed on program stop

    def _start(self) -> None:
        self._start_in_s = None
        self.state.runtime_state = RuntimeState.PLAYING
        self._executing = False
        self._busy = None
        self._async_finished()
        self._write_int(0, READY)

    def pause(self) -> None:
        """Protective stop: the program pauses (no longer 'running'), motion brakes."""
        if self.state.runtime_state == RuntimeState.PLAYING:
            self.state.runtime_state = RuntimeState.PAUSED
        self._busy = None
        if self._async_running:
            self._async_finished()
        self._write_int(0, 0)

    def resume(self) -> None:
        if self.state.runtime_state == RuntimeState.PAUSED:
            self.state.runtime_state = RuntimeState.PLAYING
            self._executing = False
            self._write_int(0, READY)

    # -- registers ----------------------------------------------------------------------

    def _write_int(self, index: int, value: int) -> None:
        self.state.out_int[self.offset + index] = value

    def _in_int(self, index: int) -> int:
        return self.state.in_int[self.offset + index]

    def _in_doubles(self, first: int, count: int) -> np.ndarray:
        base = self.offset + first
        values = np.array(self.state.in_double[base : base + count], dtype=float)
        if not np.isfinite(values).all():
            raise ScriptFaultError(f"non-finite argument in input_double_register_{base}..{base + count - 1}")
        return values

    def _async_started(self) -> None:
        self._async_running = True
        self._write_int(2, self._progress.word(0))

    def _async_finished(self) -> None:
        self._async_running = False
        self._write_int(2, self._progress.word(-1))

    # -- the main loop --------------------------------------------------------------------

    def step(self, dt_s: float) -> None:
        """One controller cycle of the script's main loop."""
        if self._start_in_s is not None:
            self._start_in_s -= dt_s
            if self._start_in_s <= 0:
                self._start()
            return
        if self.state.runtime_state != RuntimeState.PLAYING:
            return
        if self._watchdog_tripped():
            return
        self._update_async()
        if self._busy is not None:
            # A blocking call (synchronous move or stop) holds the script's main loop.
            if self._busy():
                return
            self._busy = None
            self._finish_command()
            return
        try:
            self._dispatch(self._in_int(0))
        except ScriptFaultError as fault:
            # URScript raises a runtime error on such an argument, and the program stops.
            _log.warning("control script runtime error: %s; the program stops", fault)
            self.stop_program()

    def _dispatch(self, cmd: int) -> None:
        if cmd in REALTIME:
            self._realtime(cmd)
            self._write_int(0, READY)
        elif cmd == Cmd.NO_CMD:
            self._executing = False
            self._write_int(0, READY)
        elif not self._executing:
            self._execute(cmd)

    def _watchdog_tripped(self) -> bool:
        dog = self.watchdog
        if dog is None or not dog.tripped(self.state.input_writes.get(dog.variable, 0), self._clock_ns()):
            return False
        _log.warning(
            "RTDE watchdog: no write to %s for %.3f s, stopping the program", dog.variable, dog.timeout_s
        )
        self.watchdog_trips += 1
        self.stop_program()
        return True

    def _set_watchdog(self) -> None:
        frequency_hz = float(self._in_doubles(0, 1)[0])
        variable = f"input_int_register_{self.offset}"
        if not frequency_hz > 0:
            _log.warning("setWatchdog(%r) ignored: the minimum frequency must be positive", frequency_hz)
            return
        writes = self.state.input_writes.get(variable, 0)
        self.watchdog = RtdeWatchdog(variable, frequency_hz, writes, self._clock_ns())
        _log.info("RTDE watchdog on %s at %.1f Hz (action: stop)", variable, frequency_hz)

    def _finish_command(self) -> None:
        self._write_int(0, DONE)
        self._executing = True

    def _update_async(self) -> None:
        if self._async_running and not self.motion.moving_linear:
            self._async_finished()

    def _realtime(self, cmd: int) -> None:
        m = self.motion
        if cmd == Cmd.SPEEDL:
            d = self._in_doubles(0, 8)
            # The script's speed thread re-issues speedl(t) forever: the twist holds until
            # speedStop, whatever the time argument (register double7).
            m.speed_l(d[:6], float(d[6]), 0.0)
        elif cmd == Cmd.SERVOL:
            d = self._in_doubles(0, 11)
            m.servo_l(d[:6], float(d[9]))
        elif cmd == Cmd.FORCE_MODE:
            selection = tuple(bool(self._in_int(i)) for i in range(2, 8))
            d = self._in_doubles(0, 18)
            m.force_mode(d[:6], selection, d[6:12], d[12:18])
        elif cmd in (Cmd.SPEEDJ, Cmd.SERVOJ):
            _log.debug("joint-space realtime command %d ignored (TCP-level model)", cmd)

    def _execute(self, cmd: int) -> None:
        m = self.motion
        if cmd == Cmd.STOP_SCRIPT:
            self.stop_program()
            return
        if cmd == Cmd.MOVEL:
            d = self._in_doubles(0, 8)
            if self._async_running:
                self._async_finished()  # stop_async_move(): the new move replaces it
            m.move_l(d[:6], float(d[6]), float(d[7]))
            if self._in_int(1):
                self._async_started()
            else:
                self._busy = lambda: self.motion.moving_linear
                return
        elif cmd in (Cmd.SPEED_STOP, Cmd.SERVO_STOP, Cmd.STOPL, Cmd.STOPJ):
            if self._async_running:
                self._async_finished()
            m.stop(float(self._in_doubles(0, 1)[0]))
            self._busy = lambda: self.motion.mode == "stop"
            return
        elif cmd == Cmd.FORCE_MODE_STOP:
            m.force_mode_stop()
            m.stop(10.0)
            self._busy = lambda: self.motion.mode == "stop"
            return
        elif cmd == Cmd.ZERO_FT_SENSOR:
            self._zero_ft()
        elif cmd == Cmd.SET_WATCHDOG:
            self._set_watchdog()
        elif cmd == Cmd.IS_STEADY:
            self._write_int(1, int(m.steady and m.mode == "idle"))
        elif cmd == Cmd.GET_TCP_OFFSET:
            self.state.out_double[self.offset : self.offset + 6] = [0.0] * 6
        else:
            _log.debug("command %d accepted without effect", cmd)
        self._finish_command()
