"""Command ids of ur-rtde's control script (``input_int_register_0``) and their classes.

Ids match the ``RTDE::RobotCommand::Type`` enum that the 1.6.5 client sends (docs/hardware.md §6).
"""

from __future__ import annotations

from enum import IntEnum
from typing import Final


class Cmd(IntEnum):
    """The command ids the emulated script understands."""

    NO_CMD = 0
    MOVEJ = 1
    MOVEJ_IK = 2
    MOVEL = 3
    MOVEL_FK = 4
    FORCE_MODE = 6
    FORCE_MODE_STOP = 7
    ZERO_FT_SENSOR = 8
    SPEEDJ = 9
    SPEEDL = 10
    SERVOJ = 11
    SERVOC = 12
    SET_STD_DIGITAL_OUT = 13
    SET_TOOL_DIGITAL_OUT = 14
    SPEED_STOP = 15
    SERVO_STOP = 16
    SET_PAYLOAD = 17
    TEACH_MODE = 18
    END_TEACH_MODE = 19
    FORCE_MODE_SET_DAMPING = 20
    FORCE_MODE_SET_GAIN_SCALING = 21
    SET_SPEED_SLIDER = 22
    SET_STD_ANALOG_OUT = 23
    SERVOL = 24
    TOOL_CONTACT = 25
    GET_STEPTIME = 26
    GET_ACTUAL_JOINT_POSITIONS_HISTORY = 27
    GET_TARGET_WAYPOINT = 28
    SET_TCP = 29
    GET_INVERSE_KINEMATICS = 30
    PROTECTIVE_STOP = 31
    STOPL = 33
    STOPJ = 34
    SET_WATCHDOG = 35
    IS_POSE_WITHIN_SAFETY_LIMITS = 36
    IS_JOINTS_WITHIN_SAFETY_LIMITS = 37
    GET_JOINT_TORQUES = 38
    POSE_TRANS = 39
    GET_TCP_OFFSET = 40
    JOG = 41
    JOG_STOP = 42
    GET_FORWARD_KINEMATICS_DEFAULT = 43
    GET_FORWARD_KINEMATICS_ARGS = 44
    MOVE_PATH = 45
    GET_INVERSE_KINEMATICS_DEFAULT = 46
    IS_STEADY = 47
    SET_CONF_DIGITAL_OUT = 48
    SET_INPUT_INT_REGISTER = 49
    SET_INPUT_DOUBLE_REGISTER = 50
    MOVE_UNTIL_CONTACT = 51
    FREEDRIVE_MODE = 52
    END_FREEDRIVE_MODE = 53
    GET_FREEDRIVE_STATUS = 54
    SET_EXTERNAL_FORCE_TORQUE = 55
    FT_RTDE_INPUT_ENABLE = 56
    ENABLE_EXTERNAL_FT_SENSOR = 57
    GET_ACTUAL_TOOL_FLANGE_POSE = 58
    STOP_SCRIPT = 255


#: Realtime commands: processed and answered "ready" in the same cycle (docs/hardware.md §6).
REALTIME: Final[frozenset[int]] = frozenset({24, 11, 9, 10, 6, 25, 26, 27, 38, 58, *range(66, 72)})

#: Values of ``output_int_register_0`` (offset-relative).
READY: Final = 1
DONE: Final = 2
