"""RTDE variable names, their standard types and version gates (UR RTDE guide field tables).

ur-rtde decodes data packages by name with its own type table, so the emulator must answer every
name with exactly its standard type; an unknown (or version-gated) name answers ``NOT_FOUND``.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from enum import Enum
from typing import Final


class RtdeType(Enum):
    """RTDE data types with their big-endian struct codes."""

    BOOL = "?"
    UINT8 = "B"
    UINT32 = "I"
    UINT64 = "Q"
    INT32 = "i"
    DOUBLE = "d"
    VECTOR3D = "3d"
    VECTOR6D = "6d"
    VECTOR6INT32 = "6i"
    VECTOR6UINT32 = "6I"

    @property
    def width(self) -> int:
        """How many scalars the type packs (1 for scalars)."""
        return int(self.value[:-1]) if len(self.value) > 1 else 1


@dataclass(frozen=True, kw_only=True)
class ControllerVersion:
    """The four numbers a controller reports to ``GET_URCONTROL_VERSION``."""

    major: int
    minor: int
    bugfix: int
    build: int

    @classmethod
    def parse(cls, text: str) -> ControllerVersion:
        """Parse ``"3.15.7.106331"``."""
        parts = text.split(".")
        if len(parts) != 4 or not all(p.isdigit() for p in parts):
            raise ValueError(f"Controller version {text!r} is not of the form MAJOR.MINOR.BUGFIX.BUILD.")
        major, minor, bugfix, build = (int(p) for p in parts)
        return cls(major=major, minor=minor, bugfix=bugfix, build=build)

    @property
    def is_e_series(self) -> bool:
        return self.major >= 5

    def at_least(self, cb3: tuple[int, ...] | None, e_series: tuple[int, ...] | None) -> bool:
        """True when this version passes the gate given per generation (None: never there)."""
        gate = e_series if self.is_e_series else cb3
        if gate is None:
            return False
        return (self.major, self.minor, self.bugfix) >= gate

    def __str__(self) -> str:
        return f"{self.major}.{self.minor}.{self.bugfix}.{self.build}"


_D, _V3, _V6 = RtdeType.DOUBLE, RtdeType.VECTOR3D, RtdeType.VECTOR6D

#: Standard output variables (the controller's state) and their types.
OUTPUT_TYPES: Final[dict[str, RtdeType]] = {
    "timestamp": _D,
    **{
        name: _V6
        for name in (
            "target_q",
            "target_qd",
            "target_qdd",
            "target_current",
            "target_moment",
            "actual_q",
            "actual_qd",
            "actual_current",
            "actual_current_window",
            "joint_control_output",
            "actual_TCP_pose",
            "actual_TCP_speed",
            "actual_TCP_force",
            "target_TCP_pose",
            "target_TCP_speed",
            "joint_temperatures",
            "actual_joint_voltage",
            "payload_inertia",
            "ft_raw_wrench",
            "joint_position_deviation_ratio",
            "actual_current_as_torque",
        )
    },
    "actual_digital_input_bits": RtdeType.UINT64,
    "actual_digital_output_bits": RtdeType.UINT64,
    "actual_execution_time": _D,
    "robot_mode": RtdeType.INT32,
    "joint_mode": RtdeType.VECTOR6INT32,
    "safety_mode": RtdeType.INT32,
    "safety_status": RtdeType.INT32,
    "actual_tool_accelerometer": _V3,
    "elbow_position": _V3,
    "elbow_velocity": _V3,
    "payload_cog": _V3,
    **{
        name: _D
        for name in (
            "speed_scaling",
            "target_speed_fraction",
            "actual_momentum",
            "actual_main_voltage",
            "actual_robot_voltage",
            "actual_robot_current",
            "standard_analog_input0",
            "standard_analog_input1",
            "standard_analog_output0",
            "standard_analog_output1",
            "io_current",
            "euromap67_24V_voltage",
            "euromap67_24V_current",
            "tool_analog_input0",
            "tool_analog_input1",
            "tool_output_current",
            "tool_temperature",
            "tcp_force_scalar",
            "payload",
            "collision_detection_ratio",
        )
    },
    **{
        name: RtdeType.UINT32
        for name in (
            "runtime_state",
            "robot_status_bits",
            "safety_status_bits",
            "analog_io_types",
            "euromap67_input_bits",
            "euromap67_output_bits",
            "tool_mode",
            "tool_analog_input_types",
            "output_bit_registers0_to_31",
            "output_bit_registers32_to_63",
            "input_bit_registers0_to_31",
            "input_bit_registers32_to_63",
            "script_control_line",
        )
    },
    "tool_output_voltage": RtdeType.INT32,
    "tool_output_mode": RtdeType.UINT8,
    "tool_digital_output0_mode": RtdeType.UINT8,
    "tool_digital_output1_mode": RtdeType.UINT8,
}

#: Standard input variables (written by clients) and their types.
INPUT_TYPES: Final[dict[str, RtdeType]] = {
    "speed_slider_mask": RtdeType.UINT32,
    "speed_slider_fraction": _D,
    "standard_digital_output_mask": RtdeType.UINT8,
    "standard_digital_output": RtdeType.UINT8,
    "configurable_digital_output_mask": RtdeType.UINT8,
    "configurable_digital_output": RtdeType.UINT8,
    "tool_digital_output_mask": RtdeType.UINT8,
    "tool_digital_output": RtdeType.UINT8,
    "standard_analog_output_mask": RtdeType.UINT8,
    "standard_analog_output_type": RtdeType.UINT8,
    "standard_analog_output_0": _D,
    "standard_analog_output_1": _D,
    "input_bit_registers0_to_31": RtdeType.UINT32,
    "input_bit_registers32_to_63": RtdeType.UINT32,
    "external_force_torque": _V6,
}

#: Version gates (CB3, e-Series) as (major, minor, bugfix); None = not on that generation.
VERSION_GATES: Final[dict[str, tuple[tuple[int, ...] | None, tuple[int, ...] | None]]] = {
    "payload": ((3, 11, 0), (5, 5, 1)),
    "payload_cog": ((3, 11, 0), (5, 5, 1)),
    "payload_inertia": ((3, 15, 0), (5, 11, 0)),
    "script_control_line": ((3, 14, 0), (5, 9, 0)),
    "safety_status": ((3, 10, 0), (5, 4, 0)),
    "ft_raw_wrench": (None, (5, 9, 0)),
    "actual_current_as_torque": (None, (5, 23, 0)),
    "joint_position_deviation_ratio": (None, (5, 14, 0)),
    "collision_detection_ratio": (None, (5, 14, 0)),
}

# At most 3 digits (registers go to 127): a name of thousands of digits is no register.
_REGISTER = re.compile(r"^(input|output)_(int|double|bit)_register_(\d{1,3})$")
_REGISTER_TYPES: Final = {"int": RtdeType.INT32, "double": RtdeType.DOUBLE, "bit": RtdeType.BOOL}


@dataclass(frozen=True)
class RegisterName:
    """A parsed ``{input,output}_{int,double,bit}_register_N`` name."""

    direction: str
    kind: str
    index: int


def parse_register(name: str) -> RegisterName | None:
    """The register a name denotes, or None for other names."""
    match = _REGISTER.match(name)
    if match is None:
        return None
    return RegisterName(match[1], match[2], int(match[3]))


def _register_available(reg: RegisterName, version: ControllerVersion) -> bool:
    if reg.kind == "bit":
        low_ok = 64 <= reg.index <= 127
        return low_ok and version.at_least((3, 9, 0), (5, 3, 0))
    if reg.index <= 23:
        return version.at_least((3, 4, 0), (5, 0, 0))
    return reg.index <= 47 and version.at_least((3, 9, 0), (5, 3, 0))


def output_type(name: str, version: ControllerVersion) -> RtdeType | None:
    """The type of an output (state) variable on this controller, or None if not found."""
    reg = parse_register(name)
    if reg is not None:
        return _REGISTER_TYPES[reg.kind] if _register_available(reg, version) else None
    kind = OUTPUT_TYPES.get(name)
    if kind is None:
        return None
    gate = VERSION_GATES.get(name)
    if gate is not None and not version.at_least(*gate):
        return None
    return kind


def input_type(name: str, version: ControllerVersion) -> RtdeType | None:
    """The type of an input variable on this controller, or None if not found."""
    reg = parse_register(name)
    if reg is not None:
        if reg.direction != "input" or not _register_available(reg, version):
            return None
        return _REGISTER_TYPES[reg.kind]
    return INPUT_TYPES.get(name)


def recipe_struct(types: list[RtdeType]) -> struct.Struct:
    """The big-endian struct that packs a recipe's fields (recipe id byte excluded)."""
    return struct.Struct(">" + "".join(t.value for t in types))
