"""Where the recorded wrench comes from: the controller's TCP force by default.

The recorder asks a `ForceSource` for the wrench of each robot sample before the sample is written
or synchronised; that wrench fills `tcp_force` in `/robot/state` and `/sync/sample`. Today the only
source is the controller's own estimate (`actual_TCP_force`, already in the RTDE sample). A wrist
force/torque sensor would be its own handler and a `ForceSource` returning its reading closest to
`sample.sample_ns`, selected by the rig file's `force.source` name.
"""

from __future__ import annotations

from typing import Protocol

from recorder.errors import RecorderConfigError
from recorder.interp import Vector6
from recorder.sources import RobotSample

FORCE_SOURCES = ("tcp",)


class ForceSource(Protocol):
    """Gives the wrench [Fx Fy Fz N, Tx Ty Tz N m] recorded with a robot sample."""

    @property
    def name(self) -> str:
        """What the rig file's `force.source` calls it ("tcp")."""
        ...

    def wrench(self, sample: RobotSample) -> Vector6:
        """The wrench at the time of `sample`."""
        ...


class TcpForceSource:
    """The controller's payload-compensated TCP wrench (`actual_TCP_force`), as received."""

    @property
    def name(self) -> str:
        return "tcp"

    def wrench(self, sample: RobotSample) -> Vector6:
        return sample.tcp_force


def force_source(name: str) -> ForceSource:
    """The force source a rig file names."""
    if name == "tcp":
        return TcpForceSource()
    raise RecorderConfigError(f"unknown force source {name!r}; available: {', '.join(FORCE_SOURCES)}")
