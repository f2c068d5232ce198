"""Import legacy ROS bags (takktile_ros + UR drivers) as slipkit trials.

`import_bags` reads ROS 1 `.bag` files and ROS 2 bags (sqlite3 or MCAP storage) with the message
definitions embedded in each bag, maps topics to slipkit streams (`--map STREAM=TOPIC`), and
replays them through the live recorder's handlers and synchronising loop on a virtual clock, so
an imported trial has exactly the structure of a recorded one. The way back, a trial as a rosbag2
directory, only reads trials, so it lives beside the trial readers in `schemas.bagexport`.
"""

from recorder.bagimport.convert import (
    ImportedTrial,
    ImportOptions,
    ImportProgress,
    import_bags,
    split_segments,
)
from recorder.bagimport.errors import (
    BagImportError,
    BagReadError,
    MappingSyntaxError,
    MissingTopicError,
    NoVelocitySourceError,
    UnknownTypeError,
)
from recorder.bagimport.mapping import DEFAULT_TOPICS, STREAMS, StreamMap, parse_map_options, resolve_streams
from recorder.bagimport.reader import BagFile

__all__ = [
    "DEFAULT_TOPICS",
    "STREAMS",
    "BagFile",
    "BagImportError",
    "BagReadError",
    "ImportOptions",
    "ImportProgress",
    "ImportedTrial",
    "MappingSyntaxError",
    "MissingTopicError",
    "NoVelocitySourceError",
    "StreamMap",
    "UnknownTypeError",
    "import_bags",
    "parse_map_options",
    "resolve_streams",
    "split_segments",
]
