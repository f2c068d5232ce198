"""Entity paths and timeline names of a logged trial: the one place the logger and blueprint share.

Every series entity holds one Rerun `Scalars` column (several series per entity share one static
`SeriesLines` with their names); state lanes hold `StateChange`s.
"""

from __future__ import annotations

from typing import Final

#: Timelines: MCAP log time (host wall clock anchored at trial start) and the /sync/sample index.
HOST_TIME: Final = "host_time"
SAMPLE: Final = "sample"

PRESSURE_KPA: Final = "/pressure/zeroed_kpa"
PRESSURE_COUNTS: Final = "/pressure/zeroed_counts"
TAXELS: Final = "/taxels"

SPEED: Final = "/speed/tangential"
SPEED_THRESHOLD: Final = "/speed/slip_threshold"
OMEGA: Final = "/omega/normal"
OMEGA_THRESHOLD: Final = "/omega/slip_threshold"

FORCE: Final = "/force"
FORCE_MEASURED: Final = "/force/measured"
FORCE_TARGET: Final = "/force/target"
FORCE_CONTROLLER: Final = "/force/controller"

SLIP_SERIES: Final = "/slip/label"
#: A live detector's answers (/detector/output), plotted beside the label.
DETECTOR: Final = "/detector"
DETECTOR_PROBABILITY: Final = "/detector/probability"
DETECTOR_SLIP: Final = "/detector/slip"
STATE: Final = "/state"
SLIP_STATE: Final = "/state/slip"
PHASE_STATE: Final = "/state/phase"

WORLD: Final = "/world"
SURFACE: Final = "/world/surface"
TCP_PATH: Final = "/world/tcp_path"
TCP: Final = "/world/tcp"

TRIAL_DOCUMENT: Final = "/trial"
