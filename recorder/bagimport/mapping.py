"""Which bag topic feeds which slipkit stream: defaults for takktile_ros and UR drivers, `--map`.

Streams:

* `raw`      — raw Padc (and Tadc) counts: takktile_ros `/takktile/raw` (Raw).
* `pressure` — the tactile signal that clocks `/sync/sample`: takktile_ros `/takktile/calibrated`
  (Touch: zeroed counts, *not* kPa). A topic whose type carries `temp` (a Raw) gives raw counts,
  zeroed against the tare. Without a pressure topic, the raw topic is used.
* `velocity` — the TCP twist (required): TwistStamped/Twist/... on the UR drivers' topics.
* `pose`     — the TCP pose (PoseStamped/...), optional.
* `wrench`   — the force/torque (WrenchStamped/...), optional.

Resolution per stream: a `--map STREAM=TOPIC` override (`STREAM=` disables the stream), else the
first default topic name present in the bag, else the only topic of a default type. Anything
ambiguous or missing is an error naming the candidates and the `--map` that fixes it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Final, Literal

from recorder.bagimport.errors import MappingSyntaxError, MissingTopicError, NoVelocitySourceError

Stream = Literal["raw", "pressure", "velocity", "pose", "wrench"]
STREAMS: Final[tuple[Stream, ...]] = ("raw", "pressure", "velocity", "pose", "wrench")

#: Topic names tried in order (takktile_ros; ur_modern_driver, ur_driver, ur_rtde-based drivers).
DEFAULT_TOPICS: Final[dict[Stream, tuple[str, ...]]] = {
    "raw": ("/takktile/raw",),
    "pressure": ("/takktile/calibrated",),
    "velocity": (
        "/tool_velocity",
        "/ur_driver/tool_velocity",
        "/ur_hardware_interface/tool_velocity",
        "/tcp_velocity",
        "/tcp_speed",
        "/robot/tcp_twist",
        "/tcp_twist",
    ),
    "pose": (
        "/tcp_pose",
        "/ur_driver/tcp_pose",
        "/ur_hardware_interface/tcp_pose",
        "/tool_pose",
        "/robot/tcp_pose",
    ),
    "wrench": (
        "/wrench",
        "/ur_driver/wrench",
        "/ur_hardware_interface/wrench",
        "/robotiq_ft_wrench",
        "/netft/data",
        "/robot/tcp_wrench",
        "/tcp_wrench",
    ),
}

#: Message types that identify a stream when no default name matches (the only topic of its type).
DEFAULT_TYPES: Final[dict[Stream, tuple[str, ...]]] = {
    "raw": ("takktile_ros/msg/Raw",),
    "pressure": ("takktile_ros/msg/Touch",),
    "velocity": (
        "geometry_msgs/msg/TwistStamped",
        "geometry_msgs/msg/Twist",
        "geometry_msgs/msg/TwistWithCovarianceStamped",
    ),
    "pose": ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/Pose"),
    "wrench": ("geometry_msgs/msg/WrenchStamped",),
}

_REQUIRED: Final = ("velocity",)


@dataclass(frozen=True, kw_only=True)
class StreamMap:
    """The topic of each stream (None: absent) and why it was chosen."""

    raw: str | None = None
    pressure: str | None = None
    velocity: str | None = None
    pose: str | None = None
    wrench: str | None = None
    reasons: dict[str, str] = field(default_factory=dict, compare=False)

    def topic(self, stream: Stream) -> str | None:
        value: str | None = getattr(self, stream)
        return value

    @property
    def tactile(self) -> str | None:
        """The topic that clocks the sync samples: pressure, else raw."""
        return self.pressure or self.raw

    def topics(self) -> list[str]:
        """Every distinct mapped topic."""
        return sorted({t for s in STREAMS if (t := self.topic(s)) is not None})

    def describe(self) -> str:
        return ", ".join(f"{s}={self.topic(s)} ({self.reasons.get(s, '')})" for s in STREAMS if self.topic(s))


def parse_map_options(options: Iterable[str]) -> dict[Stream, str | None]:
    """`["velocity=/slip_velocity", "wrench="]` → {"velocity": "/slip_velocity", "wrench": None}."""
    result: dict[Stream, str | None] = {}
    for option in options:
        stream, sep, topic = option.partition("=")
        stream, topic = stream.strip(), topic.strip()
        if not sep:
            raise MappingSyntaxError(
                f"--map {option!r}: expected STREAM=TOPIC, e.g. --map velocity=/tool_velocity"
            )
        if stream not in STREAMS:
            raise MappingSyntaxError(
                f"--map {option!r}: unknown stream {stream!r}; streams are {', '.join(STREAMS)}"
            )
        name: Stream = stream
        if topic and not topic.startswith("/"):
            topic = "/" + topic
        if name in result and result[name] != (topic or None):
            raise MappingSyntaxError(f"--map names stream {stream} twice")
        result[name] = topic or None
    return result


def resolve_streams(
    topics: Mapping[str, str],
    overrides: Mapping[Stream, str | None] | None = None,
    *,
    source: str = "the bag",
) -> StreamMap:
    """Choose each stream's topic from `topics` ({name: message type}) and the overrides."""
    overrides = overrides or {}
    chosen: dict[str, str | None] = {}
    reasons: dict[str, str] = {}
    for stream in STREAMS:
        topic, reason = _resolve_one(stream, topics, overrides, source)
        chosen[stream] = topic
        if reason:
            reasons[stream] = reason
    if chosen["velocity"] is None:
        names = ", ".join(DEFAULT_TOPICS["velocity"][:3])
        raise NoVelocitySourceError(
            f"{source} has no velocity source (none of {names}, ... and no single TwistStamped or "
            f"Twist topic); name one with --map velocity=TOPIC (topics: {_listing(topics)})"
        )
    if chosen["raw"] is None and chosen["pressure"] is None:
        raise MissingTopicError(
            f"{source} has no tactile data (no /takktile/raw or /takktile/calibrated, and no single "
            "takktile_ros Raw or Touch topic); name one with --map pressure=TOPIC "
            f"(topics: {_listing(topics)})"
        )
    return StreamMap(
        raw=chosen["raw"],
        pressure=chosen["pressure"],
        velocity=chosen["velocity"],
        pose=chosen["pose"],
        wrench=chosen["wrench"],
        reasons=reasons,
    )


def _resolve_one(
    stream: Stream, topics: Mapping[str, str], overrides: Mapping[Stream, str | None], source: str
) -> tuple[str | None, str]:
    if stream in overrides:
        topic = overrides[stream]
        if topic is None:
            return None, "disabled by --map"
        if topic not in topics:
            raise MissingTopicError(
                f"--map {stream}={topic}: {source} has no topic {topic} (topics: {_listing(topics)})"
            )
        return topic, "--map"
    taken = {t for s, t in overrides.items() if t is not None and s != stream}
    for name in DEFAULT_TOPICS[stream]:
        if name in topics and name not in taken:
            return name, "default topic"
    candidates = sorted(t for t, m in topics.items() if m in DEFAULT_TYPES[stream] and t not in taken)
    if len(candidates) == 1:
        return candidates[0], f"only {topics[candidates[0]].rsplit('/', 1)[-1]} topic"
    if len(candidates) > 1:
        if stream in _REQUIRED:
            raise MissingTopicError(
                f"{source} has several possible {stream} topics ({', '.join(candidates)}); "
                f"choose one with --map {stream}=TOPIC"
            )
        return (
            None,
            f"not used: several candidates ({', '.join(candidates)}); pick one with --map {stream}=TOPIC",
        )
    return None, ""


def _listing(topics: Mapping[str, str]) -> str:
    if not topics:
        return "none"
    shown = [f"{t} [{m}]" for t, m in sorted(topics.items())[:12]]
    more = len(topics) - len(shown)
    return ", ".join(shown) + (f", and {more} more" if more > 0 else "")
