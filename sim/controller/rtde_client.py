"""A minimal raw-socket RTDE client (protocol 2), independent of ur-rtde.

For conformance tests and benchmarks (docs/hardware.md §6, pitfall 5: check the emulator with a second
client): it decodes data packages with the types the server announced, like UR's own client,
and reads every package (ur-rtde keeps only the newest).
"""

from __future__ import annotations

import socket
import struct
from typing import Any

from schemas.closing import ConnectsOnEnter
from sim.controller.rtde_fields import RtdeType
from sim.errors import SimConnectionError

_HEADER = struct.Struct(">HB")


class RawRtdeClient(ConnectsOnEnter):
    """Blocking RTDE client: handshake, one output recipe, then `receive()` per package."""

    def __init__(self, host: str, port: int = 30004, *, timeout_s: float = 5.0) -> None:
        self.host = host
        self.port = port
        self.timeout_s = timeout_s
        self._sock: socket.socket | None = None
        self._buffer = bytearray()
        self._output: tuple[int, struct.Struct, list[RtdeType]] | None = None

    def connect(self) -> None:
        try:
            self._sock = socket.create_connection((self.host, self.port), self.timeout_s)
        except OSError as exc:
            raise SimConnectionError(f"Cannot connect to RTDE at {self.host}: {exc}.") from exc
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    # -- framing -------------------------------------------------------------------------

    def send_package(self, kind: str | int, payload: bytes = b"") -> None:
        """Send one package (any type byte; the size is computed)."""
        code = ord(kind) if isinstance(kind, str) else kind
        self.send_raw(_HEADER.pack(_HEADER.size + len(payload), code) + payload)

    def send_raw(self, data: bytes) -> None:
        """Send bytes as they are (for malformed-input tests)."""
        assert self._sock is not None, "connect() first"
        self._sock.sendall(data)

    def read_package(self) -> tuple[str, bytes]:
        """The next package from the server: (type character, payload)."""
        assert self._sock is not None, "connect() first"
        while True:
            if len(self._buffer) >= _HEADER.size:
                size, kind = _HEADER.unpack_from(self._buffer)
                if size < _HEADER.size:
                    raise SimConnectionError(f"RTDE server at {self.host} sent a package of size {size}.")
                if len(self._buffer) >= size:
                    payload = bytes(self._buffer[_HEADER.size : size])
                    del self._buffer[:size]
                    return chr(kind), payload
            chunk = self._sock.recv(65536)
            if not chunk:
                raise SimConnectionError(f"RTDE connection to {self.host} closed.")
            self._buffer += chunk

    def request(self, kind: str, payload: bytes = b"") -> bytes:
        """Send a request and return the payload of its reply (same package type)."""
        self.send_package(kind, payload)
        while True:
            reply_kind, reply = self.read_package()
            if reply_kind == kind:
                return reply

    # -- requests ------------------------------------------------------------------------

    def negotiate(self, version: int = 2) -> bool:
        return self.request("V", struct.pack(">H", version))[:1] == b"\x01"

    def controller_version(self) -> tuple[int, int, int, int]:
        major, minor, bugfix, build = struct.unpack(">IIII", self.request("v"))
        return major, minor, bugfix, build

    def setup_outputs(self, names: list[str], frequency_hz: float) -> tuple[int, list[str]]:
        """Returns (recipe id, type names); the recipe is kept for `receive()` when valid."""
        reply = self.request("O", struct.pack(">d", frequency_hz) + ",".join(names).encode())
        recipe_id, types = _recipe_reply(reply)
        if recipe_id and all(t in RtdeType.__members__ for t in types):
            kinds = [RtdeType[t] for t in types]
            fmt = ">B" + "".join(k.value for k in kinds)
            self._output = (recipe_id, struct.Struct(fmt), kinds)
        return recipe_id, types

    def setup_inputs(self, names: list[str]) -> tuple[int, list[str]]:
        return _recipe_reply(self.request("I", ",".join(names).encode()))

    def send_inputs(self, recipe_id: int, fmt: str, *values: Any) -> None:
        self.send_package("U", struct.pack(">B" + fmt, recipe_id, *values))

    def start(self) -> bool:
        return self.request("S")[:1] == b"\x01"

    def pause(self) -> bool:
        return self.request("P")[:1] == b"\x01"

    def receive(self) -> list[Any]:
        """The next data package's fields (vectors as tuples)."""
        assert self._output is not None, "setup_outputs() with a valid recipe first"
        recipe_id, unpacker, kinds = self._output
        while True:
            kind, payload = self.read_package()
            if kind == "U" and payload[:1] == bytes([recipe_id]):
                break
        if len(payload) != unpacker.size:
            raise SimConnectionError(f"RTDE data package of {len(payload)} bytes, {unpacker.size} expected.")
        flat = unpacker.unpack(payload)[1:]
        values: list[Any] = []
        index = 0
        for k in kinds:
            width = k.width
            values.append(flat[index] if width == 1 else tuple(flat[index : index + width]))
            index += width
        return values


def _recipe_reply(reply: bytes) -> tuple[int, list[str]]:
    """A setup reply's recipe id and type names."""
    if not reply:
        raise SimConnectionError("RTDE setup reply without a recipe id.")
    text = reply[1:].decode("ascii", "replace")
    return reply[0], text.split(",") if text else []
