"""The emulated UR10 controller: RTDE (30004), dashboard (29999), script ports (30001-30003),
ur-rtde's control-script register protocol, a TCP-level motion model and fault hooks (30211).

It runs inside the rig process (`sim.rig`); tests reach it through ur-rtde, `RawRtdeClient`
and `FaultClient`.
"""

from sim.controller.controller import Controller, ControllerConfig, Generation
from sim.controller.faults import FAULT_PORT, FaultClient
from sim.controller.motion import MotionConfig, MotionModel
from sim.controller.rtde_client import RawRtdeClient
from sim.controller.rtde_fields import ControllerVersion, RtdeType

__all__ = [
    "FAULT_PORT",
    "Controller",
    "ControllerConfig",
    "ControllerVersion",
    "FaultClient",
    "Generation",
    "MotionConfig",
    "MotionModel",
    "RawRtdeClient",
    "RtdeType",
]
