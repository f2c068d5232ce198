"""The RTDE server on port 30004: protocol 2 handshake, recipes, data packages (UR RTDE guide).

Conformance points the ur-rtde 1.6.5 client depends on: input recipes are numbered 1, 2, 3 … per
connection; name lists may end with a comma; inputs apply even before START (the IO interface
never sends START); no text messages are sent unprompted; an input another connection owns is
answered ``IN_USE`` and an unknown or version-gated name ``NOT_FOUND``.

Malformed packages (issue 13) never raise: a request the protocol answers gets its refusal
(``V`` not accepted, ``O``/``I`` recipe id 0); a data package that does not fit its recipe, or a
package size under the header's, closes that one connection with a warning. Name lists are
bounded as the guide says (2048 bytes), input recipe ids fit their byte, and a connection parses
in time slices (the reactor's), so a flood of small packages cannot make the cycle late.
"""

from __future__ import annotations

import logging
import math
import socket
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

from sim.controller.outputs import output_getter, recipe_reader
from sim.controller.reactor import Connection, Reactor
from sim.controller.rtde_fields import (
    ControllerVersion,
    RtdeType,
    input_type,
    output_type,
    recipe_struct,
)
from sim.controller.state import ControllerState

_log = logging.getLogger(__name__)

_HEADER = struct.Struct(">HB")
#: "The variable-name list is limited to 2048 bytes" (guide, setup outputs / inputs).
MAX_NAMES_BYTES = 2048
_MAX_RECIPE_ID = 255  # recipe ids are a uint8
_MAX_PACKAGE_BYTES = 65535  # the header's uint16 size
#: A recipe's output every N cycles is capped at one an hour (a tiny frequency is still valid).
_MAX_EVERY_S = 3600.0


class PackageType(IntEnum):
    """RTDE package types (guide, "Package types")."""

    REQUEST_PROTOCOL_VERSION = 86  # V
    GET_URCONTROL_VERSION = 118  # v
    TEXT_MESSAGE = 77  # M
    DATA_PACKAGE = 85  # U
    CONTROL_PACKAGE_SETUP_OUTPUTS = 79  # O
    CONTROL_PACKAGE_SETUP_INPUTS = 73  # I
    CONTROL_PACKAGE_START = 83  # S
    CONTROL_PACKAGE_PAUSE = 80  # P


#: The request handlers (`RtdeConnection` methods) by package type.
_HANDLERS: dict[int, str] = {
    PackageType.REQUEST_PROTOCOL_VERSION: "_on_protocol_version",
    PackageType.GET_URCONTROL_VERSION: "_on_get_version",
    PackageType.CONTROL_PACKAGE_SETUP_OUTPUTS: "_on_setup_outputs",
    PackageType.CONTROL_PACKAGE_SETUP_INPUTS: "_on_setup_inputs",
    PackageType.CONTROL_PACKAGE_START: "_on_start",
    PackageType.CONTROL_PACKAGE_PAUSE: "_on_pause",
    PackageType.DATA_PACKAGE: "_on_data_package",
}


@dataclass
class OutputRecipe:
    """The connection's one output recipe, packed with the header in one struct call."""

    recipe_id: int
    frequency_hz: float
    packer: struct.Struct
    read: Callable[[ControllerState], list[Any]]
    every_cycles: int = 1
    countdown: int = 0


@dataclass(frozen=True)
class InputRecipe:
    names: tuple[str, ...]
    types: tuple[RtdeType, ...]
    unpacker: struct.Struct


class InputOwners:
    """Which connection controls each input variable ("only one RTDE client … at any time")."""

    def __init__(self) -> None:
        self._owner: dict[str, int] = {}

    def in_use(self, name: str, conn_id: int) -> bool:
        return self._owner.get(name, conn_id) != conn_id

    def claim(self, names: tuple[str, ...], conn_id: int) -> None:
        for name in names:
            self._owner[name] = conn_id

    def release(self, conn_id: int) -> None:
        self._owner = {n: c for n, c in self._owner.items() if c != conn_id}


@dataclass
class RtdeContext:
    """What every RTDE connection shares: the state, the version and the control-loop rate."""

    state: ControllerState
    version: ControllerVersion
    rate_hz: float
    owners: InputOwners


def _names(payload: bytes) -> list[str]:
    # ur-rtde sends a trailing comma: drop empty names.
    return [n.strip() for n in payload.decode("ascii", "replace").split(",") if n.strip()]


class RtdeConnection(Connection):
    """One RTDE client."""

    def __init__(self, sock: socket.socket, reactor: Reactor, ctx: RtdeContext) -> None:
        super().__init__(sock, reactor)
        self.ctx = ctx
        self.protocol_version = 1
        self.output: OutputRecipe | None = None
        self.inputs: dict[int, InputRecipe] = {}
        self.started = False

    # -- framing -------------------------------------------------------------------------

    def consume(self, until_ns: int) -> bool:
        inbox = self.inbox
        pos, end = 0, len(inbox)
        size: int
        kind: int
        try:
            while end - pos >= _HEADER.size:
                size, kind = _HEADER.unpack_from(inbox, pos)
                if size < _HEADER.size:
                    self.warn("RTDE package size %d is under the header's, closing", size)
                    self.close()
                    return False
                if end - pos < size:
                    return False
                payload = bytes(inbox[pos + _HEADER.size : pos + size])
                pos += size
                self._handle(kind, payload)
                if self.closed:
                    return False
                if time.monotonic_ns() >= until_ns:
                    return end - pos >= _HEADER.size
            return False
        finally:
            del inbox[:pos]  # once per call: cheaper than per package

    def _reply(self, kind: PackageType, payload: bytes) -> None:
        self.send(_HEADER.pack(_HEADER.size + len(payload), kind) + payload)

    def on_close(self) -> None:
        self.ctx.owners.release(id(self))

    # -- requests ------------------------------------------------------------------------

    def _handle(self, kind: int, payload: bytes) -> None:
        name = _HANDLERS.get(kind)
        if name is not None:
            getattr(self, name)(payload)
        elif kind != PackageType.TEXT_MESSAGE:
            self.warn("RTDE: unknown package type %d ignored", kind)

    def _on_protocol_version(self, payload: bytes) -> None:
        if len(payload) != 2:
            self.warn("RTDE: protocol version request of %d bytes (not 2), not accepted", len(payload))
            self._reply(PackageType.REQUEST_PROTOCOL_VERSION, struct.pack(">B", 0))
            return
        (requested,) = struct.unpack(">H", payload)
        accepted = requested in (1, 2)
        if accepted:
            self.protocol_version = requested
        self._reply(PackageType.REQUEST_PROTOCOL_VERSION, struct.pack(">B", int(accepted)))

    def _on_get_version(self, _payload: bytes) -> None:
        v = self.ctx.version
        body = struct.pack(">IIII", v.major, v.minor, v.bugfix, v.build)
        self._reply(PackageType.GET_URCONTROL_VERSION, body)

    def _on_setup_outputs(self, payload: bytes) -> None:
        frequency_hz = self.ctx.rate_hz
        if self.protocol_version >= 2:
            if len(payload) < 8:
                self.warn("RTDE: setup-outputs package without its frequency, recipe refused")
                self._refuse(PackageType.CONTROL_PACKAGE_SETUP_OUTPUTS, [])
                return
            (frequency_hz,) = struct.unpack_from(">d", payload)
            payload = payload[8:]
        if len(payload) > MAX_NAMES_BYTES:
            self.warn(
                "RTDE: output names of %d bytes (limit %d), recipe refused", len(payload), MAX_NAMES_BYTES
            )
            self._refuse(PackageType.CONTROL_PACKAGE_SETUP_OUTPUTS, [])
            return
        names = _names(payload)
        types = [output_type(n, self.ctx.version) for n in names]
        type_names = [t.name if t is not None else "NOT_FOUND" for t in types]
        valid = bool(names) and all(t is not None for t in types)
        valid = valid and math.isfinite(frequency_hz) and frequency_hz > 0
        recipe = (
            self._output_recipe(names, [t for t in types if t is not None], frequency_hz) if valid else None
        )
        if recipe is None:
            self.warn("RTDE: invalid output recipe %s at %r Hz", type_names[:8], frequency_hz)
            self._refuse(PackageType.CONTROL_PACKAGE_SETUP_OUTPUTS, type_names)
            return
        self.output = recipe
        body = struct.pack(">B", recipe.recipe_id) if self.protocol_version >= 2 else b""
        self._reply(PackageType.CONTROL_PACKAGE_SETUP_OUTPUTS, body + ",".join(type_names).encode())

    def _output_recipe(
        self, names: list[str], types: list[RtdeType], frequency_hz: float
    ) -> OutputRecipe | None:
        packer = struct.Struct(">HBB" + recipe_struct(types).format[1:])
        if packer.size > _MAX_PACKAGE_BYTES:
            return None
        getters = [output_getter(n, t.width) for n, t in zip(names, types, strict=True)]
        frequency_hz = min(frequency_hz, self.ctx.rate_hz)
        # The guide: output every floor(rate / frequency) controller cycles.
        every = min(self.ctx.rate_hz / frequency_hz + 1e-9, self.ctx.rate_hz * _MAX_EVERY_S)
        return OutputRecipe(
            recipe_id=1,
            frequency_hz=frequency_hz,
            packer=packer,
            read=recipe_reader(getters),
            every_cycles=max(1, int(every)),
        )

    def _refuse(self, kind: PackageType, type_names: list[str]) -> None:
        """The answer to an invalid recipe: recipe id 0 and the types found (a protocol 1
        setup-outputs reply has no recipe id)."""
        no_id = kind == PackageType.CONTROL_PACKAGE_SETUP_OUTPUTS and self.protocol_version < 2
        body = b"" if no_id else struct.pack(">B", 0)
        self._reply(kind, body + ",".join(type_names).encode())

    def _on_setup_inputs(self, payload: bytes) -> None:
        if len(payload) > MAX_NAMES_BYTES:
            self.warn(
                "RTDE: input names of %d bytes (limit %d), recipe refused", len(payload), MAX_NAMES_BYTES
            )
            self._refuse(PackageType.CONTROL_PACKAGE_SETUP_INPUTS, [])
            return
        names = tuple(_names(payload))
        type_names: list[str] = []
        for name in names:
            kind = input_type(name, self.ctx.version)
            if kind is None:
                type_names.append("NOT_FOUND")
            elif self.ctx.owners.in_use(name, id(self)):
                type_names.append("IN_USE")
            else:
                type_names.append(kind.name)
        valid = bool(names) and all(t not in ("NOT_FOUND", "IN_USE") for t in type_names)
        if valid and len(self.inputs) >= _MAX_RECIPE_ID:
            self.warn("RTDE: %d input recipes already, recipe refused", len(self.inputs))
            valid = False
        elif not valid:
            self.warn("RTDE: invalid input recipe %s", type_names[:8])
        if not valid:
            self._refuse(PackageType.CONTROL_PACKAGE_SETUP_INPUTS, type_names)
            return
        recipe_id = len(self.inputs) + 1
        types = tuple(RtdeType[t] for t in type_names)
        self.inputs[recipe_id] = InputRecipe(names, types, recipe_struct(list(types)))
        self.ctx.owners.claim(names, id(self))
        body = struct.pack(">B", recipe_id) + ",".join(type_names).encode()
        self._reply(PackageType.CONTROL_PACKAGE_SETUP_INPUTS, body)

    def _on_start(self, _payload: bytes) -> None:
        self.started = self.output is not None or bool(self.inputs)
        self._reply(PackageType.CONTROL_PACKAGE_START, struct.pack(">B", int(self.started)))

    def _on_pause(self, _payload: bytes) -> None:
        self.started = False
        self._reply(PackageType.CONTROL_PACKAGE_PAUSE, struct.pack(">B", 1))

    def _on_data_package(self, payload: bytes) -> None:
        if not payload:
            self.warn("RTDE: data package without a recipe id, closing")
            self.close()
            return
        recipe = self.inputs.get(payload[0])
        if recipe is None:
            _log.debug("RTDE %s: data for unknown input recipe ignored", self.peer)
            return
        if len(payload) != 1 + recipe.unpacker.size:
            self.warn(
                "RTDE: data package of %d bytes for input recipe %d (%d expected), closing",
                len(payload), payload[0], 1 + recipe.unpacker.size,
            )  # fmt: skip
            self.close()
            return
        values = recipe.unpacker.unpack_from(payload, 1)
        index = 0
        for name, kind in zip(recipe.names, recipe.types, strict=True):
            width = kind.width
            value: Any = values[index] if width == 1 else values[index : index + width]
            self.ctx.state.apply_input(name, value)
            index += width

    # -- streaming ------------------------------------------------------------------------

    def stream(self, state: ControllerState) -> None:
        """Send a data package if this controller cycle is one of the recipe's."""
        recipe = self.output
        if not self.started or recipe is None:
            return
        if recipe.countdown > 0:
            recipe.countdown -= 1
            return
        recipe.countdown = recipe.every_cycles - 1
        values = recipe.read(state)
        packet = recipe.packer.pack(recipe.packer.size, PackageType.DATA_PACKAGE, 1, *values)
        self.send(packet, droppable=True)
