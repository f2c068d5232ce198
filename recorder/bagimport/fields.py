"""Read a stream's values out of a bag topic's messages by field name, whatever the version.

Each `*_fields` function inspects the topic's type (from the bag's own definitions) once and
returns a `FieldMap` whose `row(msg)` gives the values in slipkit's order, or raises
UnknownTypeError naming the fields it looked for. Messages with a std_msgs/Header are stamped with
`header.stamp`; those without (takktile_ros, geometry_msgs/Twist) with the bag's receive time.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from recorder.bagimport.errors import UnknownTypeError
from recorder.bagimport.reader import BagFile
from recorder.bagimport.rotations import quat_to_rotvec
from schemas.layout import ARRAY, BASE, NAME, NANOSEC, PRIMITIVES, SEC, SEQUENCE, Records
from schemas.rotations import quat_to_rotvec as quat_to_rotvec1

_NUMERIC = set(PRIMITIVES)
_FLOATISH = _NUMERIC - {"bool"}

Row = Callable[[Any], tuple[float, ...]]
#: How a vectorised decode turns a FieldMap's columns into rows of six values.
BulkKind = Literal["vector6", "linear3", "pose_quaternion", "velocity_flat", "flat6"]
F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
STAMP = "header.stamp"

#: Where each quantity may live, most specific first (dotted paths through nested messages).
VELOCITY_LINEAR = ("twist.twist.linear", "twist.linear", "linear", "velocity.linear", "vector")
VELOCITY_ANGULAR = ("twist.twist.angular", "twist.angular", "angular", "velocity.angular")
POSE_POSITION = ("pose.pose.position", "pose.position", "position", "transform.translation")
POSE_ORIENTATION = (
    "pose.pose.orientation",
    "pose.orientation",
    "orientation",
    "transform.rotation",
)
WRENCH_FORCE = ("wrench.force", "force")
WRENCH_TORQUE = ("wrench.torque", "torque")
FLAT_ARRAY = ("data",)


@dataclass(frozen=True, slots=True)
class FieldMap:
    """How to read one topic: the values of a message, and its header stamp if it has one."""

    topic: str
    msgtype: str
    layout: str  # which fields are used, for messages and the import report
    row: Row
    stamp: Callable[[Any], int] | None  # header.stamp in ns; None: use the bag's receive time
    columns: tuple[str, ...] = ()  # the leaf paths `row` reads, for a vectorised decode
    kind: BulkKind = "vector6"


@dataclass(frozen=True, slots=True)
class TactileFieldMap:
    """How to read a takktile_ros Raw/Touch-like topic."""

    topic: str
    msgtype: str
    layout: str
    pressure: Callable[[Any], Sequence[float]]
    temperature: Callable[[Any], Sequence[float]] | None  # `temp` on Raw; None on Touch
    stamp: Callable[[Any], int] | None
    integer: bool  # pressure stored as integers (int32[]) rather than float32[]
    temperature_field: str | None = None


# -- the type tree ---------------------------------------------------------------------------
class _Types:
    """Field lookups over one bag's typestore."""

    def __init__(self, bag: BagFile, topic: str) -> None:
        info = bag.topics.get(topic)
        if info is None:
            raise UnknownTypeError(f"{bag.path}: no topic {topic}")
        bag.require_defined(info.msgtype, topic)
        self.bag = bag
        self.topic = topic
        self.msgtype = info.msgtype
        self.defs = bag.typestore.fielddefs

    def fields(self, msgtype: str) -> dict[str, Any]:
        entry = self.defs.get(msgtype)
        return {} if entry is None else dict(entry[1])

    def resolve(self, path: str) -> Any | None:
        """The field description at a dotted path from the topic's type, or None."""
        desc: Any = (NAME, self.msgtype)
        for part in path.split("."):
            if desc[0] != NAME:
                return None
            desc = self.fields(desc[1]).get(part)
            if desc is None:
                return None
        return desc

    def is_struct_with(self, path: str, names: Sequence[str]) -> bool:
        desc = self.resolve(path)
        if desc is None or desc[0] != NAME:
            return False
        fields = self.fields(desc[1])
        return all(n in fields and _is_scalar_number(fields[n]) for n in names)

    def first_struct(self, paths: Sequence[str], names: Sequence[str]) -> str | None:
        return next((p for p in paths if self.is_struct_with(p, names)), None)

    def numeric_array(self, path: str) -> tuple[str, int | None] | None:
        """(element type, fixed length or None) of a numeric array field."""
        desc = self.resolve(path)
        if desc is None or desc[0] not in (ARRAY, SEQUENCE):
            return None
        element, length = desc[1]
        if element[0] != BASE or element[1][0] not in _NUMERIC:
            return None
        return str(element[1][0]), (int(length) if desc[0] == ARRAY else None)

    def stamp(self) -> Callable[[Any], int] | None:
        desc = self.fields(self.msgtype).get("header")
        if desc is None or desc[0] != NAME or "stamp" not in self.fields(desc[1]):
            return None
        return _header_stamp

    def field_map(
        self, layout: str, row: Row, columns: tuple[str, ...], kind: BulkKind = "vector6"
    ) -> FieldMap:
        return FieldMap(self.topic, self.msgtype, layout, row, self.stamp(), columns, kind)

    def vector_pair(self, first: str, second: str) -> FieldMap:
        """Six values from two Vector3-like structs."""
        a, b = _vector(first), _vector(second)
        return self.field_map(f"{first} + {second}", lambda m: (*a(m), *b(m)), _xyz(first) + _xyz(second))

    def flat(
        self, stream: str, layout: str, row: Row | None = None, kind: BulkKind = "flat6"
    ) -> FieldMap | None:
        """The map of a numeric `data[]` array (six values unless `row` says otherwise), if any."""
        if self.numeric_array("data") is None:
            return None
        return self.field_map(layout, row or _flat_six(self.topic, stream), FLAT_ARRAY, kind)

    def unknown(self, stream: str, looked_for: str) -> UnknownTypeError:
        return UnknownTypeError(
            f"{self.bag.path}: topic {self.topic} ({self.msgtype}) has no {stream} fields "
            f"(looked for {looked_for}); map another topic with --map {stream}=TOPIC"
        )


def _is_scalar_number(desc: Any) -> bool:
    return bool(desc[0] == BASE and desc[1][0] in _FLOATISH)


def _header_stamp(msg: Any) -> int:
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _vector(path: str) -> Callable[[Any], tuple[float, float, float]]:
    get = operator.attrgetter(path)

    def read(msg: Any) -> tuple[float, float, float]:
        v = get(msg)
        return (float(v.x), float(v.y), float(v.z))

    return read


def _flat(path: str) -> Callable[[Any], Sequence[float]]:
    return operator.attrgetter(path)


# -- streams ---------------------------------------------------------------------------------
def _xyz(path: str) -> tuple[str, ...]:
    return (f"{path}.x", f"{path}.y", f"{path}.z")


def velocity_fields(bag: BagFile, topic: str) -> FieldMap:
    """vx vy vz wx wy wz from TwistStamped, TwistWithCovariance*, Twist, Vector3Stamped or data[]."""
    types = _Types(bag, topic)
    linear = types.first_struct(VELOCITY_LINEAR, "xyz")
    angular = types.first_struct(VELOCITY_ANGULAR, "xyz")
    if linear is not None and angular is None:
        lin = _vector(linear)
        return types.field_map(
            f"{linear} (no angular part: 0)", lambda m: (*lin(m), 0.0, 0.0, 0.0), _xyz(linear), "linear3"
        )
    if linear is not None and angular is not None:
        return types.vector_pair(linear, angular)
    layout = "data[6] = vx vy vz wx wy wz, or data[3] = vx vy wz"
    flat = types.flat("velocity", layout, _flat_velocity(topic), "velocity_flat")
    if flat is None:
        raise types.unknown("velocity", "twist.linear/angular, linear/angular, vector, or data[3|6]")
    return flat


def _flat_velocity(topic: str) -> Row:
    def row(msg: Any) -> tuple[float, ...]:
        return _velocity_from_flat(topic, [float(v) for v in msg.data])

    return row


def _velocity_from_flat(topic: str, data: Sequence[float]) -> tuple[float, ...]:
    if len(data) == 6:
        return tuple(data)
    if len(data) == 3:  # the prior dataset's [vx, vy, ω]
        return (data[0], data[1], 0.0, 0.0, 0.0, data[2])
    raise UnknownTypeError(f"{topic}: a velocity data[] needs 3 or 6 values, got {len(data)}")


def pose_fields(bag: BagFile, topic: str) -> FieldMap:
    """x y z rx ry rz (rotation vector) from PoseStamped, Pose*, TransformStamped or data[6]."""
    types = _Types(bag, topic)
    position = types.first_struct(POSE_POSITION, "xyz")
    orientation = types.first_struct(POSE_ORIENTATION, "xyzw")
    if position is not None and orientation is not None:
        pos = _vector(position)
        get_q = operator.attrgetter(orientation)

        def row(msg: Any) -> tuple[float, ...]:
            q = get_q(msg)
            return (*pos(msg), *quat_to_rotvec1(_unit(float(q.w), float(q.x), float(q.y), float(q.z))))

        columns = (*_xyz(position), f"{orientation}.w", *_xyz(orientation))
        layout = f"{position} + {orientation} (quaternion)"
        return types.field_map(layout, row, columns, "pose_quaternion")
    flat = types.flat("pose", "data[6] = x y z rx ry rz")
    if flat is None:
        raise types.unknown("pose", "pose.position/orientation, transform.translation/rotation, or data[6]")
    return flat


def _unit(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n == 0.0 or not math.isfinite(n):  # an all-zero quaternion: an unset orientation
        return (1.0, 0.0, 0.0, 0.0)
    return (w / n, x / n, y / n, z / n)


def wrench_fields(bag: BagFile, topic: str) -> FieldMap:
    """Fx Fy Fz Tx Ty Tz from WrenchStamped, Wrench or data[6]."""
    types = _Types(bag, topic)
    force = types.first_struct(WRENCH_FORCE, "xyz")
    torque = types.first_struct(WRENCH_TORQUE, "xyz")
    if force is not None and torque is not None:
        return types.vector_pair(force, torque)
    flat = types.flat("wrench", "data[6] = Fx Fy Fz Tx Ty Tz")
    if flat is None:
        raise types.unknown("wrench", "wrench.force/torque, force/torque, or data[6]")
    return flat


def _flat_six(topic: str, stream: str) -> Row:
    def row(msg: Any) -> tuple[float, ...]:
        data = msg.data
        if len(data) != 6:
            raise UnknownTypeError(f"{topic}: a {stream} data[] needs 6 values, got {len(data)}")
        return tuple(float(v) for v in data)

    return row


def tactile_fields(bag: BagFile, topic: str, stream: str) -> TactileFieldMap:
    """takktile_ros Raw (`pressure`, `temp`) or Touch (`pressure`), int32[] or float32[], any header."""
    types = _Types(bag, topic)
    pressure = types.numeric_array("pressure")
    if pressure is None:
        raise types.unknown(stream, "a numeric array field named pressure (takktile_ros Raw or Touch)")
    temp_name = next((n for n in ("temp", "temperature") if types.numeric_array(n) is not None), None)
    temperature = _flat(temp_name) if temp_name is not None else None
    integer = pressure[0] not in ("float32", "float64")
    layout = f"{pressure[0]}[] pressure" + (f" + {temp_name}" if temp_name else "")
    if types.stamp() is not None:
        layout = "header + " + layout
    return TactileFieldMap(
        topic, types.msgtype, layout, _flat("pressure"), temperature, types.stamp(), integer, temp_name
    )


# -- vectorised rows ---------------------------------------------------------------------------
def bulk_stamps(records: Records, fm: FieldMap | TactileFieldMap) -> I64 | None:
    """header.stamp in ns of decoded records (0 where unset), or None without a header."""
    if fm.stamp is None:
        return None
    stamp = records[STAMP]
    stamps: I64 = stamp[SEC].astype(np.int64) * 1_000_000_000 + stamp[NANOSEC].astype(np.int64)
    return stamps


def bulk_rows(records: Records, fm: FieldMap) -> F64:
    """The (n, 6) rows `fm.row` would give, from decoded records."""
    n = records.shape[0]
    if fm.kind in ("velocity_flat", "flat6"):
        data = np.asarray(records["data"], dtype=np.float64).reshape(n, -1)
        if fm.kind == "velocity_flat" and data.shape[1] == 3:
            out = np.zeros((n, 6))
            out[:, [0, 1, 5]] = data
            return out
        if data.shape[1] != 6:
            raise UnknownTypeError(
                f"{fm.topic}: data[] needs {'3 or ' if fm.kind == 'velocity_flat' else ''}"
                f"6 values, got {data.shape[1]}"
            )
        return data
    values = np.column_stack([np.asarray(records[c], dtype=np.float64) for c in fm.columns])
    if fm.kind == "linear3":
        return np.column_stack([values, np.zeros((n, 3))])
    if fm.kind == "pose_quaternion":
        q = values[:, 3:7]
        norm = np.linalg.norm(q, axis=1, keepdims=True)
        unset = ~(np.isfinite(norm[:, 0]) & (norm[:, 0] > 0))
        q = np.where(unset[:, None], [1.0, 0.0, 0.0, 0.0], q / np.where(unset[:, None], 1.0, norm))
        return np.column_stack([values[:, :3], quat_to_rotvec(q)])
    return values
