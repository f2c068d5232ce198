"""One rosbags typestore holding the standard ROS 2 types and slipkit_msgs.

The `.msg` files under `schemas/msg/` are the single source of the message definitions; this module
registers them and produces the `ros2msg` schema text MCAP stores (the message plus its
dependencies, in the concatenated form ROS 2, Foxglove, Rerun and mcap_ros2 read). The byte
layouts the fast encoders and decoders use are derived from this typestore (`schemas.layout`).
"""

from __future__ import annotations

from functools import cache
from importlib import resources
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

MSG_PACKAGE = "slipkit_msgs"


def _msg_texts() -> dict[str, str]:
    texts: dict[str, str] = {}
    folder = resources.files("schemas") / "msg"
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".msg"):
            typename = f"{MSG_PACKAGE}/msg/{entry.name.removesuffix('.msg')}"
            texts[typename] = entry.read_text(encoding="utf-8")
    return texts


@cache
def typestore() -> Typestore:
    """The shared typestore (ROS 2 Humble standard types plus slipkit_msgs)."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    for typename, text in _msg_texts().items():
        store.register(get_types_from_msg(text, typename))
    return store


def slipkit_typenames() -> list[str]:
    """Every slipkit_msgs type name, sorted."""
    return sorted(_msg_texts())


@cache
def schema_text(typename: str) -> str:
    """The `ros2msg` schema text of a type: its definition followed by its dependencies."""
    text, _ = typestore().generate_msgdef(typename, ros_version=2)
    own = _msg_texts().get(typename)
    if own is None:
        return text
    # Keep our own definition with its comments (units, frames); rosbags drops them.
    separator = "=" * 80 + "\n"
    _, _, dependencies = text.partition(separator)
    return own.rstrip("\n") + "\n" + (separator + dependencies if dependencies else "")


def message_class(typename: str) -> Any:
    """The rosbags dataclass of a type, for building messages."""
    return typestore().types[typename]


def serialize(message: object, typename: str) -> bytes:
    """CDR bytes of a message."""
    return bytes(typestore().serialize_cdr(message, typename))


def deserialize(data: bytes | memoryview, typename: str) -> Any:
    """A message object from CDR bytes."""
    return typestore().deserialize_cdr(bytes(data), typename)
