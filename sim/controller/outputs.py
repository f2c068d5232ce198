"""Output (state) fields by name: each getter returns the field's scalars as a tuple."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from sim.controller.rtde_fields import parse_register
from sim.controller.state import ControllerState

Getter = Callable[[ControllerState], tuple[Any, ...]]

_ZERO6 = (0.0,) * 6
_ZERO3 = (0.0,) * 3
_JOINT_TEMPERATURES_C = (31.5, 32.0, 31.8, 33.1, 33.4, 32.9)
_JOINT_MODE_RUNNING = (253,) * 6
_GRAVITY_TOOL = (0.0, 0.0, 9.81)
_UR10_PAYLOAD_INERTIA = (0.0,) * 6


def _constant(value: tuple[Any, ...]) -> Getter:
    return lambda _s: value


def _bits_word(bits: Sequence[bool], offset: int) -> int:
    word = 0
    for bit in range(32):
        if bits[offset + bit]:
            word |= 1 << bit
    return word


_GETTERS: dict[str, Getter] = {
    "timestamp": lambda s: (s.timestamp_s,),
    "actual_TCP_pose": lambda s: tuple(s.tcp_pose),
    "actual_TCP_speed": lambda s: tuple(s.tcp_speed),
    "actual_TCP_force": lambda s: tuple(s.tcp_force),
    "ft_raw_wrench": lambda s: tuple(s.ft_raw_wrench),
    "target_TCP_pose": lambda s: tuple(s.target_tcp_pose),
    "target_TCP_speed": lambda s: tuple(s.target_tcp_speed),
    "target_q": lambda s: tuple(s.actual_q),
    "actual_q": lambda s: tuple(s.actual_q),
    "robot_mode": lambda s: (int(s.robot_mode),),
    "safety_mode": lambda s: (int(s.safety_mode),),
    "safety_status": lambda s: (int(s.safety_mode),),
    "runtime_state": lambda s: (int(s.runtime_state),),
    "robot_status_bits": lambda s: (s.robot_status_bits,),
    "safety_status_bits": lambda s: (s.safety_status_bits,),
    "actual_digital_output_bits": lambda s: (s.digital_output_bits,),
    "speed_scaling": lambda s: (s.speed_slider_fraction,),
    "target_speed_fraction": lambda s: (s.speed_slider_fraction,),
    "standard_analog_output0": lambda s: (s.standard_analog_output[0],),
    "standard_analog_output1": lambda s: (s.standard_analog_output[1],),
    "payload": lambda s: (s.payload_kg,),
    "actual_execution_time": lambda s: (s.execution_time_s,),
    "tcp_force_scalar": lambda s: (sum(f * f for f in s.tcp_force[:3]) ** 0.5,),
    "joint_temperatures": _constant(_JOINT_TEMPERATURES_C),
    "joint_mode": _constant(_JOINT_MODE_RUNNING),
    "actual_tool_accelerometer": _constant(_GRAVITY_TOOL),
    "actual_main_voltage": _constant((48.0,)),
    "actual_robot_voltage": _constant((48.0,)),
    "actual_robot_current": _constant((1.2,)),
    "actual_joint_voltage": _constant((47.8,) * 6),
    "payload_cog": _constant(_ZERO3),
    "payload_inertia": _constant(_UR10_PAYLOAD_INERTIA),
    "tool_temperature": _constant((35.0,)),
    "tool_output_voltage": _constant((24,)),
    "output_bit_registers0_to_31": lambda s: (_bits_word(s.out_bits, 0),),
    "output_bit_registers32_to_63": lambda s: (_bits_word(s.out_bits, 32),),
    "input_bit_registers0_to_31": lambda s: (_bits_word(s.in_bits, 0),),
    "input_bit_registers32_to_63": lambda s: (_bits_word(s.in_bits, 32),),
}


def _register_getter(name: str) -> Getter | None:
    reg = parse_register(name)
    if reg is None:
        return None
    index = reg.index
    suffix = "bits" if reg.kind == "bit" else reg.kind
    attr = ("in_" if reg.direction == "input" else "out_") + suffix
    return lambda s: (getattr(s, attr)[index],)


def output_getter(name: str, width: int) -> Getter:
    """The getter of an output field; fields the model does not drive read as zeros."""
    getter = _GETTERS.get(name) or _register_getter(name)
    if getter is not None:
        return getter
    if width == 6:
        return _constant(_ZERO6)
    if width == 3:
        return _constant(_ZERO3)
    return _constant((0,))


def recipe_reader(getters: Sequence[Getter]) -> Callable[[ControllerState], list[Any]]:
    """One function that flattens all of a recipe's fields for struct packing."""

    def read(state: ControllerState) -> list[Any]:
        values: list[Any] = []
        for getter in getters:
            values.extend(getter(state))
        return values

    return read
