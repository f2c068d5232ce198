"""Legacy ROS 1 and ROS 2 bags with known values, built with rosbags' own writers.

For the bag importer's tests and benchmark. The takktile_ros definitions are the historical
variants: `int32[]` without a header (ROS-H/ROS-G), `float32[]` without a header (2012), and the
UM-ARM-Lab fork's `int32[]` with a std_msgs/Header. Velocity and pose are linear in time
(orientation: a constant-rate rotation about z), so interpolated values at any instant are known
exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from schemas.rotations import rotvec_to_quat

Variant = Literal["int32", "float32", "header"]
VelocityType = Literal["TwistStamped", "Twist"]

RAW_DEFS: dict[Variant, str] = {
    "int32": "int32[] pressure\nint32[] temp\n",
    "float32": "float32[] pressure\nfloat32[] temp\n",
    "header": "Header header\nint32[] pressure\nint32[] temp\n",
}
TOUCH_DEFS: dict[Variant, str] = {
    "int32": "float32[] pressure\n",
    "float32": "float32[] pressure\n",
    "header": "Header header\nfloat32[] pressure\n",
}

T0_NS = 1_611_780_280_000_000_000  # 2021-01-27 20:44:40 UTC, like the prior dataset's names
ROBOT_LATENCY_NS = 2_000_000  # robot messages are received 2 ms after their header stamp
TWIST_A = np.array([0.01, -0.02, 0.001, 0.0, 0.0, 0.1])  # velocity at t0
TWIST_B = np.array([0.02, 0.01, 0.0, 0.0, 0.0, -0.05])  # its slope per second
POSE_A = np.array([0.4, -0.1, 0.3])
POSE_B = np.array([0.05, 0.02, -0.01])
YAW_RATE = 0.2  # rad/s about base z


def twist_at(t_ns: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """The true twist at times (ns)."""
    dt = (np.asarray(t_ns, dtype=np.int64) - T0_NS) / 1e9
    return TWIST_A + np.outer(dt, TWIST_B)


def pose_at(t_ns: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """The true pose (x y z rx ry rz) at times (ns)."""
    dt = (np.asarray(t_ns, dtype=np.int64) - T0_NS) / 1e9
    out = np.zeros((dt.size, 6))
    out[:, :3] = POSE_A + np.outer(dt, POSE_B)
    out[:, 5] = 0.3 + YAW_RATE * dt
    return out


@dataclass
class Recording:
    """Synthetic legacy data: tactile frames and robot samples with their times."""

    tactile_ns: npt.NDArray[np.int64]
    padc: npt.NDArray[np.int64]  # (n, 6)
    tadc: npt.NDArray[np.int64]
    robot_stamp_ns: npt.NDArray[np.int64]
    twist: npt.NDArray[np.float64]  # (m, 6)
    pose: npt.NDArray[np.float64]  # (m, 6) rotation-vector pose
    wrench: npt.NDArray[np.float64]  # (m, 6)
    header_offset_ns: int = 0  # robot header stamps on another clock, this far from the true time

    @property
    def robot_receive_ns(self) -> npt.NDArray[np.int64]:
        return self.robot_stamp_ns + ROBOT_LATENCY_NS

    @property
    def zeroed(self) -> npt.NDArray[np.float64]:
        """takktile_ros "calibrated": Padc minus the first frame."""
        zeroed: npt.NDArray[np.float64] = (self.padc - self.padc[0]).astype(np.float64)
        return zeroed


def recording(
    duration_s: float = 2.0,
    *,
    tactile_hz: float = 100.0,
    robot_hz: float = 125.0,
    gaps_s: tuple[tuple[float, float], ...] = (),
    start_ns: int = T0_NS,
) -> Recording:
    """Tactile at `tactile_hz` (without frames inside `gaps_s` intervals), robot at `robot_hz`."""
    n = round(duration_s * tactile_hz)
    t = start_ns + 5_000_000 + np.round(np.arange(n) * 1e9 / tactile_hz).astype(np.int64)
    keep = np.ones(n, dtype=bool)
    for a, b in gaps_s:
        keep &= ~((t >= start_ns + a * 1e9) & (t < start_ns + b * 1e9))
    t = t[keep]
    k = np.arange(t.size)[:, None]
    padc = (500 + (np.arange(6) * 7)[None, :] - (k * 3 + np.arange(6)[None, :]) % 50).astype(np.int64)
    tadc = np.full((t.size, 6), 498, dtype=np.int64) + np.arange(6)[None, :]
    m = round((duration_s + 0.05) * robot_hz)
    stamps = start_ns + np.round(np.arange(m) * 1e9 / robot_hz).astype(np.int64)
    wrench = np.zeros((m, 6))
    wrench[:, 2] = -2.5 + 0.1 * np.sin(np.arange(m) / 10)
    return Recording(t, padc, tadc, stamps, twist_at(stamps), pose_at(stamps), wrench)


# -- message construction -----------------------------------------------------------------------
class _Messages:
    """Message builders over one typestore (ROS 1 or ROS 2 flavour)."""

    def __init__(self, store: Typestore, ros1: bool) -> None:
        self.store = store
        self.ros1 = ros1
        self.t = store.types

    def header(self, stamp_ns: int, seq: int = 0, frame_id: str = "base") -> Any:
        time = self.t["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
        if self.ros1:
            return self.t["std_msgs/msg/Header"](seq=seq, stamp=time, frame_id=frame_id)
        return self.t["std_msgs/msg/Header"](stamp=time, frame_id=frame_id)

    def vector3(self, v: Any) -> Any:
        return self.t["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def twist(self, v: Any) -> Any:
        return self.t["geometry_msgs/msg/Twist"](linear=self.vector3(v[:3]), angular=self.vector3(v[3:]))

    def twist_stamped(self, stamp_ns: int, v: Any, seq: int) -> Any:
        return self.t["geometry_msgs/msg/TwistStamped"](
            header=self.header(stamp_ns, seq), twist=self.twist(v)
        )

    def pose_stamped(self, stamp_ns: int, p: Any, seq: int) -> Any:
        w, x, y, z = rotvec_to_quat(p[3:].tolist())
        pose = self.t["geometry_msgs/msg/Pose"](
            position=self.t["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=self.t["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        )
        return self.t["geometry_msgs/msg/PoseStamped"](header=self.header(stamp_ns, seq), pose=pose)

    def wrench_stamped(self, stamp_ns: int, f: Any, seq: int) -> Any:
        wrench = self.t["geometry_msgs/msg/Wrench"](force=self.vector3(f[:3]), torque=self.vector3(f[3:]))
        return self.t["geometry_msgs/msg/WrenchStamped"](header=self.header(stamp_ns, seq), wrench=wrench)

    def raw(self, variant: Variant, stamp_ns: int, padc: Any, tadc: Any, seq: int) -> Any:
        dtype = np.float32 if variant == "float32" else np.int32
        kwargs: dict[str, Any] = {
            "pressure": np.asarray(padc, dtype=dtype),
            "temp": np.asarray(tadc, dtype=dtype),
        }
        if variant == "header":
            kwargs["header"] = self.header(stamp_ns, seq, "takktile")
        return self.t["takktile_ros/msg/Raw"](**kwargs)

    def touch(self, variant: Variant, stamp_ns: int, zeroed: Any, seq: int) -> Any:
        kwargs: dict[str, Any] = {"pressure": np.asarray(zeroed, dtype=np.float32)}
        if variant == "header":
            kwargs["header"] = self.header(stamp_ns, seq, "takktile")
        return self.t["takktile_ros/msg/Touch"](**kwargs)


def _store(ros1: bool, variant: Variant) -> Typestore:
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    prefix = "" if ros1 else "std_msgs/"  # ROS 1 resolves a bare `Header` to std_msgs/Header
    for name, text in (("Raw", RAW_DEFS[variant]), ("Touch", TOUCH_DEFS[variant])):
        store.register(
            get_types_from_msg(
                text.replace("Header header", f"{prefix}Header header"), f"takktile_ros/msg/{name}"
            )
        )
    return store


@dataclass(frozen=True, kw_only=True)
class BagSpec:
    """What to put in a bag."""

    variant: Variant = "int32"
    raw_topic: str | None = "/takktile/raw"
    touch_topic: str | None = "/takktile/calibrated"
    velocity_topic: str | None = "/tool_velocity"
    velocity_type: VelocityType = "TwistStamped"
    pose_topic: str | None = "/tcp_pose"
    wrench_topic: str | None = None


def _records(rec: Recording, spec: BagSpec, msgs: _Messages) -> list[tuple[int, str, str, Any]]:
    """(receive ns, topic, type, message) for everything in the bag."""
    out: list[tuple[int, str, str, Any]] = []
    zeroed = rec.zeroed
    for i, t in enumerate(rec.tactile_ns.tolist()):
        if spec.raw_topic:
            out.append(
                (
                    t,
                    spec.raw_topic,
                    "takktile_ros/msg/Raw",
                    msgs.raw(spec.variant, t, rec.padc[i], rec.tadc[i], i),
                )
            )
        if spec.touch_topic:
            out.append(
                (t, spec.touch_topic, "takktile_ros/msg/Touch", msgs.touch(spec.variant, t, zeroed[i], i))
            )
    receive = rec.robot_receive_ns.tolist()
    for j, stamp in enumerate(rec.robot_stamp_ns.tolist()):
        if spec.velocity_topic:
            if spec.velocity_type == "Twist":
                out.append(
                    (receive[j], spec.velocity_topic, "geometry_msgs/msg/Twist", msgs.twist(rec.twist[j]))
                )
            else:
                out.append(
                    (
                        receive[j],
                        spec.velocity_topic,
                        "geometry_msgs/msg/TwistStamped",
                        msgs.twist_stamped(stamp + rec.header_offset_ns, rec.twist[j], j),
                    )
                )
        if spec.pose_topic:
            out.append(
                (
                    receive[j],
                    spec.pose_topic,
                    "geometry_msgs/msg/PoseStamped",
                    msgs.pose_stamped(stamp + rec.header_offset_ns, rec.pose[j], j),
                )
            )
        if spec.wrench_topic:
            out.append(
                (
                    receive[j],
                    spec.wrench_topic,
                    "geometry_msgs/msg/WrenchStamped",
                    msgs.wrench_stamped(stamp + rec.header_offset_ns, rec.wrench[j], j),
                )
            )
    out.sort(key=lambda r: r[0])
    return out


def write_ros1_bag(path: Path, rec: Recording, spec: BagSpec | None = None) -> Path:
    """A ROS 1 .bag (lz4 chunks) written with rosbags.rosbag1.Writer."""
    spec = spec or BagSpec()
    store = _store(True, spec.variant)
    msgs = _Messages(store, ros1=True)
    records = _records(rec, spec, msgs)
    writer = Writer1(path)
    writer.set_compression(Writer1.CompressionFormat.LZ4)
    with writer:
        connections: dict[str, Any] = {}
        for t, topic, typename, msg in records:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, typename, typestore=store)
            writer.write(connections[topic], t, store.serialize_ros1(msg, typename))
    return path


def write_ros2_bag(
    path: Path, rec: Recording, spec: BagSpec | None = None, *, storage: Literal["sqlite3", "mcap"] = "mcap"
) -> Path:
    """A rosbag2 directory (version 9, sqlite3 or MCAP storage) written with rosbags.rosbag2.Writer."""
    spec = spec or BagSpec()
    store = _store(False, spec.variant)
    msgs = _Messages(store, ros1=False)
    records = _records(rec, spec, msgs)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer2(path, version=9, storage_plugin=plugin) as writer:
        connections: dict[str, Any] = {}
        for t, topic, typename, msg in records:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, typename, typestore=store)
            writer.write(connections[topic], t, store.serialize_cdr(msg, typename))
    return path
