"""The emulated controller's state as RTDE sees it: registers, modes, status bits, TCP values.

One mutable object, owned by the rig's single event-loop thread (no locks needed). The RTDE
server reads output fields by name through `output_getter` and writes inputs with `apply_input`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

from sim.controller.rtde_fields import parse_register

_REGISTERS = 48
_BIT_REGISTERS = 128


class RuntimeState(IntEnum):
    """``runtime_state`` values (UR RTDE guide)."""

    STOPPING = 0
    STOPPED = 1
    PLAYING = 2
    PAUSING = 3
    PAUSED = 4
    RESUMING = 5


class RobotMode(IntEnum):
    """``robot_mode`` values."""

    POWER_OFF = 3
    IDLE = 5
    RUNNING = 7


class SafetyMode(IntEnum):
    """``safety_mode`` values."""

    NORMAL = 1
    PROTECTIVE_STOP = 3


class SafetyStatusBit(IntEnum):
    """Bit numbers of ``safety_status_bits``."""

    IS_NORMAL_MODE = 0
    IS_REDUCED_MODE = 1
    IS_PROTECTIVE_STOPPED = 2
    IS_EMERGENCY_STOPPED = 7


class RobotStatusBit(IntEnum):
    """Bit numbers of ``robot_status_bits``."""

    IS_POWER_ON = 0
    IS_PROGRAM_RUNNING = 1


def _zeros6() -> list[float]:
    return [0.0] * 6


#: A plausible UR10 joint configuration for a downward-pointing tool (rad); TCP-level
#: kinematics only, so it stays fixed.
HOME_Q_RAD = (0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0)


@dataclass
class ControllerState:
    """Everything the output recipes can ask for, updated each controller cycle."""

    timestamp_s: float = 0.0
    tcp_pose: list[float] = field(default_factory=_zeros6)
    tcp_speed: list[float] = field(default_factory=_zeros6)
    tcp_force: list[float] = field(default_factory=_zeros6)
    ft_raw_wrench: list[float] = field(default_factory=_zeros6)
    target_tcp_pose: list[float] = field(default_factory=_zeros6)
    target_tcp_speed: list[float] = field(default_factory=_zeros6)
    actual_q: list[float] = field(default_factory=lambda: list(HOME_Q_RAD))
    runtime_state: RuntimeState = RuntimeState.STOPPED
    robot_mode: RobotMode = RobotMode.RUNNING
    protective_stop: bool = False
    program_running: bool = False
    speed_slider_fraction: float = 1.0
    digital_output_bits: int = 0
    standard_analog_output: list[float] = field(default_factory=lambda: [0.0, 0.0])
    external_force_torque: list[float] = field(default_factory=_zeros6)
    payload_kg: float = 0.0
    execution_time_s: float = 0.0
    in_int: list[int] = field(default_factory=lambda: [0] * _REGISTERS)
    in_double: list[float] = field(default_factory=lambda: [0.0] * _REGISTERS)
    in_bits: list[bool] = field(default_factory=lambda: [False] * _BIT_REGISTERS)
    out_int: list[int] = field(default_factory=lambda: [0] * _REGISTERS)
    out_double: list[float] = field(default_factory=lambda: [0.0] * _REGISTERS)
    out_bits: list[bool] = field(default_factory=lambda: [False] * _BIT_REGISTERS)
    _pending_masks: dict[str, int] = field(default_factory=dict)
    #: How many data packages have written each input field: the RTDE watchdog watches these.
    input_writes: dict[str, int] = field(default_factory=dict)

    @property
    def safety_mode(self) -> SafetyMode:
        return SafetyMode.PROTECTIVE_STOP if self.protective_stop else SafetyMode.NORMAL

    @property
    def safety_status_bits(self) -> int:
        if self.protective_stop:
            return 1 << SafetyStatusBit.IS_PROTECTIVE_STOPPED
        return 1 << SafetyStatusBit.IS_NORMAL_MODE

    @property
    def robot_status_bits(self) -> int:
        bits = 1 << RobotStatusBit.IS_POWER_ON
        if self.runtime_state == RuntimeState.PLAYING:
            bits |= 1 << RobotStatusBit.IS_PROGRAM_RUNNING
        return bits

    # -- inputs ------------------------------------------------------------------------------

    def apply_input(self, name: str, value: Any) -> None:
        """Apply one input field of a client's data package (masks apply to their values)."""
        self.input_writes[name] = self.input_writes.get(name, 0) + 1
        reg = parse_register(name)
        if reg is not None:
            registers: dict[str, list[Any]] = {
                "int": self.in_int,
                "double": self.in_double,
                "bit": self.in_bits,
            }
            target = registers[reg.kind]
            target[reg.index] = value
            return
        if name.endswith("_mask"):
            self._pending_masks[name[: -len("_mask")]] = int(value)
            return
        setter = _INPUT_SETTERS.get(name)
        if setter is not None:
            setter(self, value)

    def _masked_bits(self, name: str, value: int, shift: int, width: int) -> None:
        mask = self._pending_masks.get(name, 0) & ((1 << width) - 1)
        cleared = self.digital_output_bits & ~(mask << shift)
        self.digital_output_bits = cleared | ((int(value) & mask) << shift)

    def _set_slider(self, value: float) -> None:
        if self._pending_masks.get("speed_slider", 0) & 1:
            self.speed_slider_fraction = min(max(float(value), 0.0), 1.0)

    def _set_analog(self, index: int, value: float) -> None:
        if self._pending_masks.get("standard_analog_output", 0) & (1 << index):
            self.standard_analog_output[index] = float(value)

    def _set_input_bits(self, offset: int, value: int) -> None:
        for bit in range(32):
            self.in_bits[offset + bit] = bool((int(value) >> bit) & 1)


_INPUT_SETTERS: dict[str, Callable[[ControllerState, Any], None]] = {
    "standard_digital_output": lambda s, v: s._masked_bits("standard_digital_output", v, 0, 8),
    "configurable_digital_output": lambda s, v: s._masked_bits("configurable_digital_output", v, 8, 8),
    "tool_digital_output": lambda s, v: s._masked_bits("tool_digital_output", v, 16, 2),
    "speed_slider_fraction": lambda s, v: s._set_slider(v),
    "standard_analog_output_0": lambda s, v: s._set_analog(0, v),
    "standard_analog_output_1": lambda s, v: s._set_analog(1, v),
    "input_bit_registers0_to_31": lambda s, v: s._set_input_bits(0, v),
    "input_bit_registers32_to_63": lambda s, v: s._set_input_bits(32, v),
    "external_force_torque": lambda s, v: setattr(s, "external_force_torque", list(v)),
}
