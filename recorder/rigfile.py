"""The rig file (`rig.toml`): which devices, how they are mounted, the rate and the limits.

Example (every key optional; command-line flags override the file)::

    [robot]
    url = "ur://192.168.1.10"
    rtde_frequency_hz = -1                  # -1: the controller's own rate (125 Hz CB3)
    tcp_offset = [0, 0, 0.05, 0, 0, 0]      # TCP in the flange frame: x y z [m], rx ry rz [rad]

    [takktile]
    url = "takktile://usb"                  # or "takktile://usb?serial=..."
    unit = 0                                # the row feeding /sync/sample; omit: first fully alive
    sensor_to_tcp = [0, 0, 0, 0, 0, 0]      # sensor frame in the TCP frame (pose, m and rad)
    sample_delay_us = 10000                 # conversion to arrival; omit: from the board's timer

    [recording]
    rate_hz = 100.0
    sync = "interpolate"                    # or "last"

    [force]
    source = "tcp"                          # the controller's TCP wrench, or "ft300" (a wrist sensor)
    url = "ft300+serial:///dev/ttyUSB0"     # ft300: or "ft300+urcap://192.168.1.10" (the URCap)
    mount_rotation = [0, 0, 0]              # ft300: sensor axes in the TCP frame (rotation vector)
    tip_m = [0, 0, 0.075]                   # ft300: the fingertip in the sensor frame [m]
    tool_mass_kg = 0.30                     # ft300: what hangs below the sensor (0: tare only)
    tool_cog_m = [0, 0, 0.03]               # ft300: its centre of mass in the sensor frame [m]

    [limits]                                # recorder.limits.SafetyLimits, each under its ceiling
    max_force_n = 10.0                      # ceiling 10 N
    max_speed_mps = 0.1                     # ceiling 0.25 m/s
    max_angular_speed_radps = 1.0           # ceiling pi rad/s
    workspace_min_m = [-1.3, -1.3, 0.0]     # base frame box the TCP must stay in (within ±1.3 m)
    workspace_max_m = [1.3, 1.3, 1.3]
    stale_after_s = 0.25                    # ceiling 0.5 s: controller silence = link lost

`slipkit run PLAN --rig rig.toml` takes the rig from this file and lets the plan's ``[rig]`` and
``[rig.safety]`` override it key by key (`RigFile.given` says which keys the file set). The file
is read with `recorder.tomltable` (a typo is an error naming the closest key) and must be a
regular file of at most 1 MiB nesting at most 16 levels (`recorder.configfile`).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from recorder.configfile import ConfigFileError, read_toml
from recorder.errors import RecorderConfigError
from recorder.force import FORCE_SOURCES
from recorder.ft_mount import FtMount
from recorder.limits import SafetyLimits
from recorder.sync import SYNC_MODES, SyncMode
from recorder.tomltable import Table, dataclass_from

#: A commented rig file to fill in (`slipkit init` copies it); the README shows the same text.
RIG_TEMPLATE = Path(__file__).with_name("rig_template.toml")

Pose6 = tuple[float, float, float, float, float, float]
ZERO_POSE: Pose6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
URL_SCHEMES = {
    "robot": ("ur://",),
    "takktile": ("takktile://",),
    "force": ("ft300+serial://", "ft300+urcap://"),
}


def _vector(name: str, value: Sequence[float], n: int) -> None:
    if len(value) != n or not all(math.isfinite(v) for v in value):
        raise RecorderConfigError(f"{name} must be {n} finite numbers, got {list(value)!r}")


@dataclass(frozen=True, kw_only=True)
class RigConfig:
    """A validated rig description."""

    robot_url: str = ""
    rtde_frequency_hz: float = -1.0
    tcp_offset: Pose6 = ZERO_POSE
    takktile_url: str = "takktile://usb"
    unit: int | None = None
    sensor_to_tcp: Pose6 = ZERO_POSE
    sample_delay_us: float | None = None  # a frame's sample time = receipt − this (None: timer)
    rate_hz: float = 100.0
    sync: SyncMode = "interpolate"
    force_source: str = "tcp"
    force_url: str = ""  # the wrist sensor (force_source ft300)
    force_mount: FtMount = field(default_factory=FtMount)
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    source: str = ""  # the file it came from, for messages

    def __post_init__(self) -> None:
        if self.robot_url and not self.robot_url.startswith(URL_SCHEMES["robot"]):
            raise RecorderConfigError(f"robot URL must look like ur://HOST, got {self.robot_url!r}")
        if not self.takktile_url.startswith(URL_SCHEMES["takktile"]):
            raise RecorderConfigError(
                f"TakkTile URL must look like takktile://usb or takktile://sim, got {self.takktile_url!r}"
            )
        if self.unit is not None and not 0 <= self.unit <= 7:
            raise RecorderConfigError(f"unit must be a board row 0..7, got {self.unit}")
        if self.sample_delay_us is not None and not (
            math.isfinite(self.sample_delay_us) and 0 <= self.sample_delay_us <= 1e6
        ):
            raise RecorderConfigError(f"sample_delay_us must be within 0..1e6 us, got {self.sample_delay_us}")
        if not (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 1000.0):
            raise RecorderConfigError(f"rate_hz must be within 1..1000 Hz, got {self.rate_hz}")
        if self.rtde_frequency_hz != -1.0 and not 0 < self.rtde_frequency_hz <= 500:
            raise RecorderConfigError(
                f"rtde_frequency_hz must be -1 (controller default) or within (0, 500], "
                f"got {self.rtde_frequency_hz}"
            )
        _vector("tcp_offset", self.tcp_offset, 6)
        _vector("sensor_to_tcp", self.sensor_to_tcp, 6)
        if self.sync not in SYNC_MODES:
            raise RecorderConfigError(f"sync must be one of {', '.join(SYNC_MODES)}, got {self.sync!r}")
        if self.force_source not in FORCE_SOURCES:
            raise RecorderConfigError(
                f"force source must be one of {', '.join(FORCE_SOURCES)}, got {self.force_source!r}"
            )
        if self.force_url and not self.force_url.startswith(URL_SCHEMES["force"]):
            raise RecorderConfigError(
                "force URL must look like ft300+serial:///dev/ttyUSB0 or ft300+urcap://HOST, "
                f"got {self.force_url!r}"
            )
        if self.force_source == "ft300" and not self.force_url:
            raise RecorderConfigError(
                'force source ft300 needs its URL: [force] url = "ft300+serial:///dev/ttyUSB0" '
                '(USB adapter) or "ft300+urcap://ROBOT_IP" (the Robotiq URCap on the controller)'
            )

    def with_overrides(self, **overrides: Any) -> RigConfig:
        """A copy with the given fields replaced; None values (flags not given) are ignored."""
        given = {k: v for k, v in overrides.items() if v is not None}
        unknown = set(given) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise RecorderConfigError(f"unknown rig setting(s): {', '.join(sorted(unknown))}")
        return dataclasses.replace(self, **given)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (stored in the trial's software configuration)."""
        return dataclasses.asdict(self)


@dataclass(frozen=True, kw_only=True)
class RigFile:
    """A rig file read: the rig, and which keys the file set (``"limits.max_speed_mps"``, ...)."""

    config: RigConfig
    given: frozenset[str] = frozenset()


#: The tables of a rig file.
TABLES = ("robot", "takktile", "recording", "force", "limits")


def parse_rig(data: Mapping[str, Any], *, source: str = "rig file") -> RigConfig:
    """A RigConfig from parsed TOML; unknown tables or keys are errors naming the likely key."""
    return read_rig_data(data, source=source).config


def read_rig_data(data: Mapping[str, Any], *, source: str = "rig file") -> RigFile:
    """`parse_rig`, also telling which keys the file set."""
    try:
        return _read(dict(data), source)
    except RecorderConfigError as exc:
        raise RecorderConfigError(f"{source}: {exc}") from exc


def _read(data: dict[str, Any], source: str) -> RigFile:
    top = Table(data, "")
    for name in data:
        if name not in TABLES:
            close = difflib.get_close_matches(name, TABLES, n=1)
            hint = f"; did you mean [{close[0]}]?" if close else f" (known: {', '.join(sorted(TABLES))})"
            top.fail(f"unknown table [{name}]{hint}")
    robot, takktile, recording = top.table("robot"), top.table("takktile"), top.table("recording")
    force, limits = top.table("force"), top.table("limits")
    kwargs: dict[str, Any] = {
        "source": source,
        "robot_url": robot.string("url", ""),
        "rtde_frequency_hz": robot.number("rtde_frequency_hz", -1.0, "Hz"),
        "tcp_offset": _pose(robot, "tcp_offset"),
        "takktile_url": takktile.string("url", "takktile://usb"),
        # raw() first: a key read only when given must still count as known for typo hints
        "unit": takktile.integer("unit", -1) if takktile.raw("unit") is not None else None,
        "sensor_to_tcp": _pose(takktile, "sensor_to_tcp"),
        "sample_delay_us": (
            takktile.number("sample_delay_us", 0.0, "us")
            if takktile.raw("sample_delay_us") is not None
            else None
        ),
        "rate_hz": recording.number("rate_hz", 100.0, "Hz"),
        "sync": recording.string("sync", "interpolate"),
        "force_source": force.string("source", "tcp"),
        "force_url": force.string("url", ""),
    }
    mount: dict[str, Any] = {}
    for key, name in _MOUNT_KEYS.items():
        if force.has(key):
            mount[name] = force.vector(key, 3, "rad" if key == "mount_rotation" else "m")
        else:
            force.raw(key)  # known, not given
    if force.has("tool_mass_kg"):
        mount["tool_mass_kg"] = force.number("tool_mass_kg", 0.0, "kg")
    force.raw("tool_mass_kg")
    kwargs["force_mount"] = force.build(FtMount, **mount)
    kwargs["limits"] = dataclass_from(SafetyLimits, limits)
    for table in (robot, takktile, recording, force):
        table.finish()
    given = frozenset(f"{name}.{key}" for name in TABLES for key in top.table(name).data)
    return RigFile(config=top.build(RigConfig, **kwargs), given=given)


def _pose(table: Table, key: str) -> Pose6:
    if not table.has(key):
        table.raw(key)
        return ZERO_POSE
    v = table.vector(key, 6, "m, rad")
    return (v[0], v[1], v[2], v[3], v[4], v[5])


#: [force] keys that describe the sensor's mounting (fields of FtMount), but its mass.
_MOUNT_KEYS = {"mount_rotation": "rotation", "tip_m": "tip_m", "tool_cog_m": "tool_cog_m"}


def load_rig(path: Path | str) -> RigConfig:
    """Read and validate a rig file (a regular file, bounded in size and depth)."""
    return read_rig(path).config


def read_rig(path: Path | str) -> RigFile:
    """`load_rig`, also telling which keys the file set."""
    p = Path(path)
    try:
        data = read_toml(p, "rig")
    except ConfigFileError as exc:
        raise ConfigFileError(f"cannot read rig file {exc}") from exc
    return read_rig_data(data, source=str(p))
