"""CDR encoders for the recorder's high-rate messages, many messages per call.

Four messages go out per TakkTile frame, one per robot sample and one per wrist-sensor reading,
hundreds a second live and tens of thousands a second in a replay. Each encoder fills one numpy
structured array through the message's layout, derived from its `.msg` definition
(`schemas.layout.FixedLayout.plan`); this module only says which value goes in which field.
A field added to a definition and not given here is an error, never a silent zero
(`tests/recorder/test_encode.py` reads every field back with rosbags' own deserialiser).
Low-rate messages (diagnostics, maneuver state) use the generic serializer.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from typing import Any

import numpy as np
import numpy.typing as npt

from schemas import layout as schemas_layout
from schemas.layout import FixedLayout

ROBOT_STATE = "slipkit_msgs/msg/RobotState"
SYNC_SAMPLE = "slipkit_msgs/msg/SyncSample"
TAKKTILE_RAW = "slipkit_msgs/msg/TakkTileRaw"
TAKKTILE_PRESSURE = "slipkit_msgs/msg/TakkTilePressure"
FT_WRENCH = "slipkit_msgs/msg/FtWrench"
DETECTOR_OUTPUT = "slipkit_msgs/msg/DetectorOutput"
#: SyncSample's seven 6-vectors, in the order `sync_sample_rows` takes them
SYNC_ARRAYS = (
    "pressure_kpa",
    "pressure_zeroed_kpa",
    "pressure_zeroed_counts",
    "temperature_c",
    "tcp_pose",
    "tcp_speed",
    "tcp_force",
)
Rows = schemas_layout.Rows  # (n, message size) bytes


@cache
def _layout(typename: str, frame_id: str, sequences: tuple[str, ...] = (), length: int = 0) -> FixedLayout:
    counts = dict.fromkeys(sequences, length)
    return FixedLayout.plan(typename, strings={"header.frame_id": frame_id}, counts=counts)


def _encode(typename: str, frame_id: str, wall_ns: npt.NDArray[np.int64], **values: Any) -> Rows:
    return _layout(typename, frame_id).encode({"header.stamp": wall_ns, **values}, len(wall_ns))


def _same_shape(what: str, *arrays: npt.NDArray[Any]) -> int:
    """The common width n of (k, n) arrays; ValueError if they differ."""
    shape = np.shape(arrays[0])
    if len(shape) != 2 or any(np.shape(a) != shape for a in arrays[1:]):
        raise ValueError(f"{what} must be (k, n) arrays of one shape")
    return int(shape[1])


# -- batches ----------------------------------------------------------------------------------
def robot_state_rows(
    *,
    wall_ns: npt.NDArray[np.int64],
    seq: npt.NDArray[np.int64],
    controller_time_s: npt.NDArray[np.float64],
    receive_ns: npt.NDArray[np.int64],
    sample_ns: npt.NDArray[np.int64],
    values: npt.NDArray[np.float64],
    frame_id: str = "",
) -> Rows:
    """slipkit_msgs/msg/RobotState of many samples: `values` is (n, 18) = pose, speed, force."""
    return _encode(
        ROBOT_STATE,
        frame_id,
        wall_ns,
        seq=seq,
        controller_time_s=controller_time_s,
        receive_ns=receive_ns,
        sample_ns=sample_ns,
        tcp_pose=values[:, 0:6],
        tcp_speed=values[:, 6:12],
        tcp_force=values[:, 12:18],
    )


def ft_wrench_rows(
    *,
    wall_ns: npt.NDArray[np.int64],
    seq: npt.NDArray[np.int64],
    device_seq: npt.NDArray[np.int64],
    receive_ns: npt.NDArray[np.int64],
    wrench: npt.NDArray[np.float64],
    frame_id: str = "",
) -> Rows:
    """slipkit_msgs/msg/FtWrench of many readings: `wrench` is (n, 6)."""
    return _encode(
        FT_WRENCH, frame_id, wall_ns, seq=seq, device_seq=device_seq, receive_ns=receive_ns, wrench=wrench
    )


def takktile_raw_rows(
    *,
    wall_ns: npt.NDArray[np.int64],
    seq: npt.NDArray[np.int64],
    receive_ns: npt.NDArray[np.int64],
    sample_ns: npt.NDArray[np.int64],
    pressure_adc: npt.NDArray[np.int64],
    temperature_adc: npt.NDArray[np.int64],
    frame_id: str = "",
) -> Rows:
    """slipkit_msgs/msg/TakkTileRaw of many frames: (k, n) count arrays."""
    n = _same_shape("pressure and temperature counts", pressure_adc, temperature_adc)
    layout = _layout(TAKKTILE_RAW, frame_id, ("pressure_adc", "temperature_adc"), n)
    fields = {"header.stamp": wall_ns, "seq": seq, "receive_ns": receive_ns, "sample_ns": sample_ns}
    return layout.encode(
        {**fields, "pressure_adc": pressure_adc, "temperature_adc": temperature_adc}, len(seq)
    )


def takktile_pressure_rows(
    *,
    wall_ns: npt.NDArray[np.int64],
    seq: npt.NDArray[np.int64],
    pressure_kpa: npt.NDArray[np.float64],
    pressure_zeroed_kpa: npt.NDArray[np.float64],
    temperature_c: npt.NDArray[np.float64],
    frame_id: str = "",
) -> Rows:
    """slipkit_msgs/msg/TakkTilePressure of many frames: (k, n) arrays."""
    arrays = {
        "pressure_kpa": pressure_kpa,
        "pressure_zeroed_kpa": pressure_zeroed_kpa,
        "temperature_c": temperature_c,
    }
    n = _same_shape("pressure, zeroed pressure and temperature", *arrays.values())
    layout = _layout(TAKKTILE_PRESSURE, frame_id, tuple(arrays), n)
    return layout.encode({"header.stamp": wall_ns, "seq": seq, **arrays}, len(seq))


def detector_output_rows(
    *,
    wall_ns: npt.NDArray[np.int64],
    sync_seq: npt.NDArray[np.int64],
    probability: npt.NDArray[np.float32],
    slip: npt.NDArray[np.bool_],
    inference_ns: npt.NDArray[np.int64],
    frame_id: str = "",
) -> Rows:
    """slipkit_msgs/msg/DetectorOutput of many windows."""
    return _encode(
        DETECTOR_OUTPUT,
        frame_id,
        wall_ns,
        sync_seq=sync_seq,
        probability=probability,
        slip=slip,
        inference_ns=inference_ns,
    )


def sync_sample_rows(
    *,
    wall_ns: npt.NDArray[np.int64],
    seq: npt.NDArray[np.int64],
    takktile_seq: npt.NDArray[np.int64],
    robot_seq: npt.NDArray[np.int64],
    stamp_ns: npt.NDArray[np.int64],
    sync_mode: int,
    robot_valid: npt.NDArray[np.bool_],
    robot_age_ns: npt.NDArray[np.int64],
    robot_skew_ns: npt.NDArray[np.int64],
    arrays: Sequence[npt.NDArray[np.float64]],
    frame_id: str = "",
) -> Rows:
    """slipkit_msgs/msg/SyncSample of many samples: `arrays` are the seven (n, 6) `SYNC_ARRAYS`."""
    return _encode(
        SYNC_SAMPLE,
        frame_id,
        wall_ns,
        seq=seq,
        takktile_seq=takktile_seq,
        robot_seq=robot_seq,
        stamp_ns=stamp_ns,
        sync_mode=sync_mode,
        robot_valid=robot_valid,
        robot_age_ns=robot_age_ns,
        robot_skew_ns=robot_skew_ns,
        **dict(zip(SYNC_ARRAYS, arrays, strict=True)),
    )


# -- one message: batches of one, until every caller batches ----------------------------------
