"""The batch encoders write what rosbags' own CDR deserialiser reads back, field by field, and
follow the `.msg` definitions: a field added to a definition fails them, a moved one is followed."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from importlib import resources
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from recorder import encode
from schemas import layout
from schemas.types import MSG_PACKAGE, typestore

WALL_NS = 1_733_000_000_123_456_789
K = 5  # messages per batch
rng = np.random.default_rng(15)


def ints(low: int = -(2**40), high: int = 2**40) -> npt.NDArray[np.int64]:
    return rng.integers(low, high, K, dtype=np.int64)


def floats(*shape: int) -> npt.NDArray[np.float64]:
    return rng.normal(size=(K, *shape)) * 100


def wall() -> npt.NDArray[np.int64]:
    return WALL_NS + ints(0, 10**12)


# (encoder keyword arguments) -> {field of the message: the values it must hold, one per message}
Expected = Callable[[dict[str, Any]], dict[str, Any]]
#: an encoder, the type it writes, its keyword arguments, and what each field must then hold
Case = tuple[Callable[..., encode.Rows], str, dict[str, Any], Expected]


def robot_state() -> Case:
    kwargs = {"wall_ns": wall(), "seq": ints(0), "controller_time_s": floats(), "receive_ns": ints(),
              "sample_ns": ints(), "values": floats(18)}  # fmt: skip
    return encode.robot_state_rows, encode.ROBOT_STATE, kwargs, lambda a: {
        "seq": a["seq"], "controller_time_s": a["controller_time_s"], "receive_ns": a["receive_ns"],
        "sample_ns": a["sample_ns"], "tcp_pose": a["values"][:, :6], "tcp_speed": a["values"][:, 6:12],
        "tcp_force": a["values"][:, 12:],
    }  # fmt: skip


def ft_wrench() -> Case:
    kwargs = {
        "wall_ns": wall(),
        "seq": ints(0),
        "device_seq": ints(0),
        "receive_ns": ints(),
        "wrench": floats(6),
    }
    return (
        encode.ft_wrench_rows,
        encode.FT_WRENCH,
        kwargs,
        lambda a: {k: a[k] for k in ("seq", "device_seq", "receive_ns", "wrench")},
    )


def sync_sample() -> Case:
    arrays = [floats(6) for _ in encode.SYNC_ARRAYS]
    arrays[1][0] = np.nan  # NaN travels as NaN
    kwargs = {"wall_ns": wall(), "seq": ints(0), "takktile_seq": ints(0), "robot_seq": ints(0),
              "stamp_ns": ints(), "sync_mode": 1, "robot_valid": rng.random(K) < 0.5,
              "robot_age_ns": ints(), "robot_skew_ns": ints(), "arrays": arrays}  # fmt: skip
    scalars = ("seq", "takktile_seq", "robot_seq", "stamp_ns", "robot_valid", "robot_age_ns", "robot_skew_ns")
    return encode.sync_sample_rows, encode.SYNC_SAMPLE, kwargs, lambda a: {
        **{k: a[k] for k in scalars}, "sync_mode": np.full(K, a["sync_mode"]),
        **dict(zip(encode.SYNC_ARRAYS, a["arrays"], strict=True)),
    }  # fmt: skip


def detector_output() -> Case:
    kwargs = {"wall_ns": wall(), "sync_seq": ints(0), "probability": rng.random(K).astype(np.float32),
              "slip": rng.random(K) < 0.5, "inference_ns": ints(0)}  # fmt: skip
    fields = ("sync_seq", "probability", "slip", "inference_ns")
    return encode.detector_output_rows, encode.DETECTOR_OUTPUT, kwargs, lambda a: {k: a[k] for k in fields}


def takktile_raw(n: int) -> Case:
    padc, tadc = rng.integers(0, 1024, (2, K, n))
    kwargs = {"wall_ns": wall(), "seq": ints(0), "receive_ns": ints(), "sample_ns": ints(),
              "pressure_adc": padc, "temperature_adc": tadc}  # fmt: skip
    fields = ("seq", "receive_ns", "sample_ns", "pressure_adc", "temperature_adc")
    return encode.takktile_raw_rows, encode.TAKKTILE_RAW, kwargs, lambda a: {k: a[k] for k in fields}


def takktile_pressure(n: int) -> Case:
    kwargs = {"wall_ns": wall(), "seq": ints(0), "pressure_kpa": floats(n), "pressure_zeroed_kpa": floats(n),
              "temperature_c": floats(n)}  # fmt: skip
    fields = ("seq", "pressure_kpa", "pressure_zeroed_kpa", "temperature_c")
    return (
        encode.takktile_pressure_rows,
        encode.TAKKTILE_PRESSURE,
        kwargs,
        lambda a: {k: a[k] for k in fields},
    )


CASES = {
    "robot_state": robot_state,
    "ft_wrench": ft_wrench,
    "sync_sample": sync_sample,
    "detector_output": detector_output,
    **{f"takktile_raw_{n}": lambda n=n: takktile_raw(n) for n in (0, 1, 6, 7, 18)},
    **{f"takktile_pressure_{n}": lambda n=n: takktile_pressure(n) for n in (0, 1, 6, 7)},
}


def check_against_rosbags(name: str, frame_id: str, store: Typestore) -> None:
    encoder, typename, kwargs, expected_of = CASES[name]()
    rows = encoder(**kwargs, frame_id=frame_id)
    expected = expected_of(kwargs)
    defined = [field for field, _ in store.fielddefs[typename][1]]
    assert sorted(expected) == sorted(set(defined) - {"header"}), "the test must check every field"
    assert rows.shape[0] == K
    for i in range(K):
        msg = store.deserialize_cdr(rows[i].tobytes(), typename)  # rosbags, not our layout
        assert msg.header.frame_id == frame_id
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == kwargs["wall_ns"][i]
        for field, values in expected.items():
            np.testing.assert_array_equal(getattr(msg, field), values[i], err_msg=field)
        # and byte for byte what rosbags writes (padding included)
        assert bytes(store.serialize_cdr(msg, typename)) == rows[i].tobytes()


@pytest.mark.parametrize("frame_id", ["", "b", "takktile_0"])
@pytest.mark.parametrize("name", CASES)
def test_every_field_reads_back_with_rosbags(name: str, frame_id: str) -> None:
    check_against_rosbags(name, frame_id, typestore())


def test_mismatched_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match="one shape"):
        encode.takktile_raw_rows(
            wall_ns=wall(), seq=ints(0), receive_ns=ints(), sample_ns=ints(),
            pressure_adc=np.zeros((K, 6)), temperature_adc=np.zeros((K, 5)),
        )  # fmt: skip
    with pytest.raises(ValueError, match="one shape"):
        encode.takktile_pressure_rows(
            wall_ns=wall(), seq=ints(0), pressure_kpa=floats(6), pressure_zeroed_kpa=floats(6),
            temperature_c=floats(6)[:, :0],
        )  # fmt: skip


# -- the encoders follow the .msg files ----------------------------------------------------------
def store_with(typename: str, edit: Callable[[str], str]) -> Typestore:
    """Today's typestore with the `.msg` text of `typename` edited."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    for entry in (resources.files("schemas") / "msg").iterdir():
        if entry.name.endswith(".msg"):
            name = f"{MSG_PACKAGE}/msg/{entry.name.removesuffix('.msg')}"
            text = entry.read_text(encoding="utf-8")
            store.register(get_types_from_msg(edit(text) if name == typename else text, name))
    return store


@pytest.fixture
def definitions(monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[[Typestore], None]]:
    """Swap the definitions the encoders lay their messages out by."""

    def use(store: Typestore) -> None:
        monkeypatch.setattr(layout, "typestore", lambda: store)
        encode._layout.cache_clear()

    yield use
    encode._layout.cache_clear()


def test_a_field_added_to_a_definition_fails_the_encoder(definitions: Callable[[Typestore], None]) -> None:
    definitions(store_with(encode.SYNC_SAMPLE, lambda t: t + "float64 contact_area_mm2\n"))
    with pytest.raises(ValueError, match="no value for the field contact_area_mm2"):
        check_against_rosbags("sync_sample", "", store_with(encode.SYNC_SAMPLE, lambda t: t))


def test_a_field_moved_in_a_definition_is_followed(definitions: Callable[[Typestore], None]) -> None:
    def move(text: str) -> str:  # robot_valid (bool) to the end: every offset after it shifts
        lines = text.splitlines(keepends=True)
        moved = next(line for line in lines if line.startswith("bool robot_valid"))
        return "".join(line for line in lines if line is not moved) + moved

    store = store_with(encode.SYNC_SAMPLE, move)
    definitions(store)
    check_against_rosbags("sync_sample", "tool0", store)
