"""Messages of every slipkit type, with values that exercise every field."""

from __future__ import annotations

from typing import Any

import numpy as np

from schemas.types import message_class
from schemas.writer import TrialWriter


def sample_messages(writer: TrialWriter, i: int) -> dict[str, Any]:
    """One message per slipkit topic, stamped at sample `i`."""
    stamp = i * 10_000_000
    header = writer.header(stamp, "fingertip")
    vec = np.arange(6, dtype=np.float64) * 0.5 + i
    status_cls = message_class("diagnostic_msgs/msg/DiagnosticStatus")
    kv_cls = message_class("diagnostic_msgs/msg/KeyValue")
    return {
        "/takktile/raw": message_class("slipkit_msgs/msg/TakkTileRaw")(
            header=header,
            seq=i,
            receive_ns=stamp,
            sample_ns=stamp - 10_000_000,
            pressure_adc=np.arange(12, dtype=np.uint16) + i % 7,
            temperature_adc=np.full(12, 498, np.uint16),
        ),
        "/takktile/pressure": message_class("slipkit_msgs/msg/TakkTilePressure")(
            header=header,
            seq=i,
            pressure_kpa=np.full(12, 101.3) + i,
            pressure_zeroed_kpa=np.full(12, 0.5),
            temperature_c=np.full(12, 25.0),
        ),
        "/robot/state": message_class("slipkit_msgs/msg/RobotState")(
            header=header,
            seq=i,
            controller_time_s=i * 0.008,
            receive_ns=stamp,
            sample_ns=stamp - 1000,
            tcp_pose=vec,
            tcp_speed=vec * 2,
            tcp_force=vec * 3,
        ),
        "/sync/sample": message_class("slipkit_msgs/msg/SyncSample")(
            header=header,
            seq=i,
            takktile_seq=i,
            robot_seq=i,
            stamp_ns=stamp,
            sync_mode=i % 2,
            robot_valid=bool(i % 3),
            robot_age_ns=i,
            robot_skew_ns=-i,
            pressure_kpa=vec,
            pressure_zeroed_kpa=vec,
            pressure_zeroed_counts=-vec,
            temperature_c=vec,
            tcp_pose=vec,
            tcp_speed=vec,
            tcp_force=vec,
        ),
        "/maneuver/state": message_class("slipkit_msgs/msg/ManeuverState")(
            header=header,
            seq=i,
            stamp_ns=stamp,
            phase=i % 8,
            stroke_index=i - 1,
            stroke_direction_rad=0.25 * i,
            commanded_twist=vec,
            target_force_n=5.0,
            measured_force_n=4.9,
        ),
        "/ft/wrench": message_class("slipkit_msgs/msg/FtWrench")(
            header=writer.header(stamp, "ft300_sensor"),
            seq=i,
            device_seq=i + 3,
            receive_ns=stamp,
            wrench=-vec,
        ),
        "/detector/output": message_class("slipkit_msgs/msg/DetectorOutput")(
            header=header,
            sync_seq=i,
            probability=0.125 * (i % 9),
            slip=i % 3 == 0,
            inference_ns=1000 + i,
        ),
        "/diagnostics": message_class("diagnostic_msgs/msg/DiagnosticArray")(
            header=header,
            status=[
                status_cls(
                    level=0,
                    name="takktile",
                    message=f"gap {i}",
                    hardware_id="sim",
                    values=[kv_cls(key="gaps", value=str(i))],
                )
            ][: i % 2],
        ),
    }
