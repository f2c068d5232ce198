"""Topic names and the message type recorded on each (one type per topic)."""

from __future__ import annotations

from typing import Final

from schemas import vocabulary as v

TAKKTILE_RAW: Final = "/takktile/raw"
TAKKTILE_PRESSURE: Final = "/takktile/pressure"
ROBOT_STATE: Final = "/robot/state"
SYNC_SAMPLE: Final = "/sync/sample"
MANEUVER_STATE: Final = "/maneuver/state"
FT_WRENCH: Final = "/ft/wrench"
DETECTOR_OUTPUT: Final = "/detector/output"
DIAGNOSTICS: Final = "/diagnostics"

#: The type each slipkit topic carries. The writer refuses any other type on these topics.
TOPIC_TYPES: Final[dict[str, str]] = {
    TAKKTILE_RAW: v.TAKKTILE_RAW_TYPE,
    TAKKTILE_PRESSURE: v.TAKKTILE_PRESSURE_TYPE,
    ROBOT_STATE: v.ROBOT_STATE_TYPE,
    SYNC_SAMPLE: v.SYNC_SAMPLE_TYPE,
    MANEUVER_STATE: v.MANEUVER_STATE_TYPE,
    FT_WRENCH: v.FT_WRENCH_TYPE,
    DETECTOR_OUTPUT: v.DETECTOR_OUTPUT_TYPE,
    DIAGNOSTICS: v.DIAGNOSTIC_ARRAY_TYPE,
}
