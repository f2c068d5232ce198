"""schemas.layout and schemas.codec read every field as rosbags' own serialiser wrote it.

Random messages of every slipkit type and of standard ROS types (CDR, and ROS 1 for bags) are
serialised by rosbags; the layout's records and the codec's columns must hold each field's value,
found by walking the rosbags message object, not our layout.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from schemas.codec import decode_rows, encode_columns
from schemas.layout import ARRAY, BASE, NAME, PRIMITIVES, TIME_TYPES, FixedLayout, NotFixedLayout
from schemas.types import slipkit_typenames, typestore

N = 4
STANDARD = ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/PoseWithCovarianceStamped",
            "geometry_msgs/msg/WrenchStamped", "sensor_msgs/msg/Imu", "std_msgs/msg/Float64MultiArray",
            "diagnostic_msgs/msg/DiagnosticArray")  # fmt: skip
TAKKTILE_RAW_ROS1 = "int32[] pressure\nfloat32[] temp\nstring label\nbool[3] flags\nint8 sign\ntime t\n"


class Messages:
    """Random messages of one type, and the value of every leaf by its dotted path."""

    def __init__(self, store: Typestore, typename: str, seed: int, length: int = 3) -> None:
        self.store = store
        self.rng = np.random.default_rng(seed)
        self.length = length  # of every sequence and string (one layout for the stream)
        self.messages = [self.message(typename) for _ in range(N)]
        self.typename = typename

    def message(self, typename: str) -> Any:
        fields = self.store.fielddefs[typename][1]
        return self.store.types[typename](**{name: self.value(desc) for name, desc in fields})

    def value(self, desc: Any) -> Any:
        kind, detail = desc
        if kind == NAME:
            return self.message(detail)
        if kind == BASE:
            return self.scalar(detail[0])
        (element_kind, element), count = detail
        count = count if kind == ARRAY else self.length
        if element_kind == BASE and element[0] != "string":
            return np.array([self.scalar(element[0]) for _ in range(count)], dtype=PRIMITIVES[element[0]])
        return [self.value((element_kind, element)) for _ in range(count)]

    def scalar(self, prim: str) -> Any:
        if prim == "string":
            return "".join(self.rng.choice(list("abcxyz_0"), self.length))
        dtype = PRIMITIVES[prim]
        if dtype.kind == "b":
            return bool(self.rng.random() < 0.5)
        if dtype.kind == "f":
            return float(dtype.type(self.rng.normal() * 1e3))
        info = np.iinfo(dtype)
        return int(
            self.rng.integers(info.min, info.max, endpoint=True, dtype=np.int64 if info.min else np.uint64)
        )

    def leaves(self, message: Any, typename: str, prefix: str = "") -> dict[str, Any]:
        """{dotted path: value}; a Time or Duration as ns, like the layout's time leaves."""
        out: dict[str, Any] = {}
        for name, (kind, detail) in self.store.fielddefs[typename][1]:
            path, value = f"{prefix}{name}", getattr(message, name)
            if kind == NAME and detail in TIME_TYPES:
                out[path] = value.sec * 1_000_000_000 + value.nanosec
            elif kind == NAME:
                out.update(self.leaves(value, detail, f"{path}."))
            elif kind == BASE or isinstance(value, np.ndarray):
                out[path] = value
            else:  # arrays of strings or messages: one leaf per element
                element_kind, element = detail[0]
                for i, item in enumerate(value):
                    if element_kind == NAME:
                        out.update(self.leaves(item, element, f"{path}.{i}."))
                    else:
                        out[f"{path}.{i}"] = item
        return out


def record_value(records: Any, layout: FixedLayout, path: str, i: int) -> Any:
    leaf = layout.leaf(path)
    assert leaf is not None, path
    if leaf.kind == "time":
        stamp = records[path][i]
        return int(stamp["sec"]) * 1_000_000_000 + int(stamp["nanosec"])
    if leaf.kind == "string":
        return records[path][i].decode() if leaf.nbytes else ""
    if leaf.count is not None and not leaf.nbytes:
        return np.zeros(0)
    return records[path][i]


def check_records(store: Typestore, typename: str, *, ros1: bool, seed: int, length: int = 3) -> FixedLayout:
    sample = Messages(store, typename, seed, length)
    serialise = store.serialize_ros1 if ros1 else store.serialize_cdr
    blobs = [bytes(serialise(m, typename)) for m in sample.messages]
    layout = FixedLayout.of(typename, blobs[0], store, ros1=ros1)
    records = layout.records(blobs)
    for i, message in enumerate(sample.messages):
        expected = sample.leaves(message, typename)
        assert sorted(expected) == sorted(leaf.path for leaf in layout.leaves)
        for path, value in expected.items():
            np.testing.assert_array_equal(record_value(records, layout, path, i), value, err_msg=path)
    return layout


@pytest.mark.parametrize("typename", [*slipkit_typenames(), *STANDARD])
@pytest.mark.parametrize("length", [0, 1, 3])
def test_cdr_records_hold_what_rosbags_wrote(typename: str, length: int) -> None:
    check_records(typestore(), typename, ros1=False, seed=length, length=length)


@pytest.mark.parametrize(
    "typename", ["geometry_msgs/msg/TwistStamped", "takktile/msg/Raw", "std_msgs/msg/Header"]
)
def test_ros1_records_hold_what_rosbags_wrote(typename: str) -> None:
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg(TAKKTILE_RAW_ROS1, "takktile/msg/Raw"))
    check_records(store, typename, ros1=True, seed=1)


@pytest.mark.parametrize("typename", slipkit_typenames())
@pytest.mark.parametrize("length", [0, 2])
def test_columns_hold_what_rosbags_wrote(typename: str, length: int) -> None:
    store = typestore()
    sample = Messages(store, typename, seed=7, length=length)
    blobs = [bytes(store.serialize_cdr(m, typename)) for m in sample.messages]
    columns = decode_rows(typename, np.array([np.frombuffer(b, np.uint8) for b in blobs]))
    expected: dict[str, list[Any]] = {}
    for message in sample.messages:
        for path, value in sample.leaves(message, typename).items():
            name = path.replace(".", "_") + ("_ns" if path == "header.stamp" else "")
            if isinstance(value, np.ndarray):  # arrays are flattened, one column per element
                for j, v in enumerate(value):
                    expected.setdefault(f"{name}_{j}", []).append(v)
            else:
                expected.setdefault(name, []).append(value)
    assert list(columns) == list(expected)
    for name, values in expected.items():
        assert columns[name].to_list() == values, name


def test_encode_columns_is_read_back_by_rosbags() -> None:
    store, typename = typestore(), "slipkit_msgs/msg/ManeuverState"
    template = Messages(store, typename, seed=3).messages[0]
    stamps = np.arange(N, dtype=np.int64) * 10**9 + 5
    twist = np.arange(N * 6, dtype=np.float64).reshape(N, 6)
    columns = {"header_stamp_ns": stamps, "commanded_twist": twist, "phase": np.full(N, 4)}
    rows = encode_columns(typename, bytes(store.serialize_cdr(template, typename)), columns)
    for i in range(N):
        msg = store.deserialize_cdr(rows[i].tobytes(), typename)
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamps[i]
        np.testing.assert_array_equal(msg.commanded_twist, twist[i])
        assert msg.phase == 4 and msg.header.frame_id == template.header.frame_id
        assert msg.target_force_n == template.target_force_n  # not given: the template's
    with pytest.raises(ValueError, match="no number or time column nope"):
        encode_columns(typename, bytes(store.serialize_cdr(template, typename)), {"nope": stamps})


def test_messages_of_another_layout_are_refused() -> None:
    store, typename = typestore(), "slipkit_msgs/msg/TakkTilePressure"
    three = [bytes(store.serialize_cdr(m, typename)) for m in Messages(store, typename, 0, 3).messages]
    four = [bytes(store.serialize_cdr(m, typename)) for m in Messages(store, typename, 0, 4).messages]
    layout = FixedLayout.of(typename, three[0])
    with pytest.raises(NotFixedLayout, match="differ in length"):
        layout.records([three[0], four[0]])
    moved = Messages(store, typename, 0, 3).messages[0]
    moved.pressure_kpa = moved.pressure_kpa[:2]  # one value moved to the next array: same size
    moved.temperature_c = np.concatenate([moved.temperature_c, [1.0]])
    other = bytes(store.serialize_cdr(moved, typename))
    assert len(other) == layout.size
    with pytest.raises(NotFixedLayout, match="lengths differ"):
        layout.records([three[0], other])
    with pytest.raises(NotFixedLayout, match="not little-endian"):
        FixedLayout.of(typename, b"\x00\x00" + three[0][2:])
    with pytest.raises(NotFixedLayout, match="size does not match"):
        FixedLayout.of(typename, three[0][:-1])
    at = layout.lengths[-1][0]  # the last sequence's length, garbled
    with pytest.raises(NotFixedLayout, match="runs past the end"):
        FixedLayout.of(typename, three[0][:at] + b"\xff\xff\xff\x7f" + three[0][at + 4 :])


def test_a_plan_needs_every_sequence_length_and_every_value() -> None:
    with pytest.raises(ValueError, match="no length planned for the sequence pressure_adc"):
        FixedLayout.plan("slipkit_msgs/msg/TakkTileRaw")
    plan = FixedLayout.plan("slipkit_msgs/msg/FtWrench", strings={"header.frame_id": "ft"})
    values = {"header.stamp": [1], "seq": [2], "device_seq": [3], "receive_ns": [4]}
    with pytest.raises(ValueError, match="no value for the field wrench"):
        plan.encode(values, 1)
    with pytest.raises(ValueError, match=r"no number or time field header\.frame_id"):
        plan.encode({**values, "wrench": np.zeros((1, 6)), "header.frame_id": ["x"]}, 1)
