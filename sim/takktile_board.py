"""Emulated TakkTile boards behind a pyusb backend: `usb.core.find(..., backend=...)` finds them.

    backend = EmulatedTakkTileBackend(BoardConfig(serial="A1"), FeedSource(feed_client))
    backend.add_board(BoardConfig(serial="B2"), ConstantSource())   # a second board
    dev = usb.core.find(idVendor=0x59E3, idProduct=0x74C7, backend=backend)

    backend = EmulatedTakkTileBackend.from_feed("127.0.0.1", 30210)  # owns its FeedClient

From a replay rig's feed (`slipkit sim --replay TRIAL`) the board becomes the trial's: its alive
map, serial and chip coefficients, sending the recorded counts (sim/replay_packets.py).

The driver above pyusb is the same code for real and emulated boards. Fault hooks: `unplug()`,
`replug()`, `stall(seconds)` (per board, by serial; the first board by default).
"""

from __future__ import annotations

import array
import dataclasses
import itertools
import threading
from dataclasses import dataclass, field
from typing import Any

import usb.backend

from sim.errors import SimConfigError
from sim.feed import FEED_PORT, FeedClient
from sim.takktile_descriptors import (
    CONFIGURATION,
    ENDPOINTS,
    INTERFACE,
    MANUFACTURER,
    PRODUCT,
    DescriptorType,
    DeviceDescriptor,
    Endpoint,
    StringIndex,
    langid_descriptor,
    string_descriptor,
    usb_error,
)
from sim.takktile_firmware import BoardConfig, EmulatedBoard
from sim.takktile_sources import ConstantSource, FeedSource, PressureSource, ReplayFeedSource

#: How long `from_feed` waits for the rig's first packet (it sends one every controller cycle).
FIRST_PACKET_TIMEOUT_S = 2.0

_BUS = 1
_FIRST_ADDRESS = 5
_DIR_IN = 0x80
_TYPE_MASK = 0x60
_TYPE_STANDARD = 0x00
_TYPE_VENDOR = 0x40
_GET_STATUS = 0x00
_GET_DESCRIPTOR = 0x06
_GET_CONFIGURATION = 0x08


def _clipped_to_length(kind: int, request: int, value: int) -> bool:
    """Whether the firmware cuts this reply to wLength. Only its GET_DESCRIPTOR path does, and
    not for the serial-number string (USB_Device_GetInternalSerialDescriptor sends it whole);
    vendor replies go out at their own size (USB_ep0_send), so a short wLength overflows."""
    serial = (DescriptorType.STRING << 8) | StringIndex.SERIAL
    return kind == _TYPE_STANDARD and request == _GET_DESCRIPTOR and value != serial


@dataclass(frozen=True)
class _DeviceId:
    """What `enumerate_devices` yields: a board as it was enumerated."""

    board: EmulatedBoard
    generation: int


@dataclass
class _Handle:
    board: EmulatedBoard
    generation: int
    claimed: set[int] = field(default_factory=set)


class EmulatedTakkTileBackend(usb.backend.IBackend):  # type: ignore[misc]  # pyusb is untyped
    """A pyusb backend presenting one or more emulated TakkTile boards."""

    def __init__(self, config: BoardConfig | None = None, source: PressureSource | None = None):
        super().__init__()
        self._lock = threading.Lock()
        self._addresses = itertools.count(_FIRST_ADDRESS)
        self._boards: list[EmulatedBoard] = []
        self._feed: FeedClient | None = None  # closed with the backend when from_feed made it
        self.add_board(config or BoardConfig(), source)

    @classmethod
    def from_feed(
        cls, host: str, port: int = FEED_PORT, config: BoardConfig | None = None
    ) -> EmulatedTakkTileBackend:
        """A board fed by the simulated rig's world feed (`takktile://sim?feed=HOST:PORT`).

        Connects a `sim.feed.FeedClient` (SimConnectionError if the rig is unreachable); the
        backend's `close()` closes it. A replay rig's feed makes the board the replayed trial's
        (its alive map and chip coefficients; its serial unless `config` names one).
        """
        client = FeedClient(host, port)
        client.connect()
        try:
            client.wait_first_packet(FIRST_PACKET_TIMEOUT_S)
            source: PressureSource = FeedSource(client)
            replayed = client.replay_board
            if replayed is not None:
                base = config or BoardConfig()
                config = dataclasses.replace(
                    base,
                    alive_map=replayed.alive_map,
                    coefficient_bytes=replayed.coefficient_bytes,
                    serial=base.serial or replayed.serial,
                    failed_sensors=(),
                )
                source = ReplayFeedSource(client)
            backend = cls(config, source)
        except BaseException:
            client.close()
            raise
        backend._feed = client
        return backend

    # --- boards and faults ---------------------------------------------------------------------

    def add_board(self, config: BoardConfig, source: PressureSource | None = None) -> EmulatedBoard:
        """Plug in another board (serials must differ); without a source it reads atmosphere."""
        with self._lock:
            if any(b.serial == config.serial for b in self._boards):
                raise SimConfigError(f"an emulated board with serial {config.serial!r} exists")
            board = EmulatedBoard(config, source or ConstantSource(), self._allocate_address)
            self._boards.append(board)
            return board

    def _allocate_address(self) -> int:
        return next(self._addresses)

    @property
    def boards(self) -> tuple[EmulatedBoard, ...]:
        return tuple(self._boards)

    def board(self, serial: str | None = None) -> EmulatedBoard:
        """The board with `serial` (the first board when None)."""
        if serial is None:
            return self._boards[0]
        for b in self._boards:
            if b.serial == serial:
                return b
        raise KeyError(f"no emulated TakkTile with serial {serial!r}")

    def unplug(self, serial: str | None = None) -> None:
        self.board(serial).unplug()

    def replug(self, serial: str | None = None) -> None:
        self.board(serial).replug()

    def stall(self, seconds: float, serial: str | None = None) -> None:
        self.board(serial).stall(seconds)

    def close(self) -> None:
        """Stop every board's producer thread (and the feed client `from_feed` opened)."""
        for b in self._boards:
            b.close()
        feed, self._feed = self._feed, None
        if feed is not None:
            feed.close()

    def _finalize_object(self) -> None:
        self.close()

    # --- enumeration and descriptors -----------------------------------------------------------

    def enumerate_devices(self) -> list[_DeviceId]:
        return [_DeviceId(b, b.generation) for b in self._boards if b.plugged]

    def get_parent(self, dev: _DeviceId) -> None:
        return None

    def get_device_descriptor(self, dev: _DeviceId) -> DeviceDescriptor:
        port = self._boards.index(dev.board) + 1
        return DeviceDescriptor(bus=_BUS, address=dev.board.address, port_number=port)

    def get_configuration_descriptor(self, dev: _DeviceId, config: int) -> Any:
        if config != 0:
            raise IndexError(f"invalid configuration index {config}")
        return CONFIGURATION

    def get_interface_descriptor(self, dev: _DeviceId, intf: int, alt: int, config: int) -> Any:
        if config != 0 or intf != 0 or alt != 0:
            raise IndexError(f"invalid interface/alternate setting index {intf}/{alt}")
        return INTERFACE

    def get_endpoint_descriptor(self, dev: _DeviceId, ep: int, intf: int, alt: int, config: int) -> Any:
        if config != 0 or intf != 0 or alt != 0 or not 0 <= ep < len(ENDPOINTS):
            raise IndexError(f"invalid endpoint index {ep}")
        return ENDPOINTS[ep]

    # --- handles -------------------------------------------------------------------------------

    def open_device(self, dev: _DeviceId) -> _Handle:
        dev.board.check(dev.generation)
        if dev.board.config.permission_denied:
            raise usb_error("access")
        return _Handle(dev.board, dev.generation)

    def close_device(self, dev_handle: _Handle) -> None:
        dev_handle.claimed.clear()

    def set_configuration(self, dev_handle: _Handle, config_value: int) -> None:
        self._check(dev_handle)
        if config_value not in (0, CONFIGURATION.bConfigurationValue):
            raise usb_error("not_found")
        dev_handle.board.configuration = config_value

    def get_configuration(self, dev_handle: _Handle) -> int:
        self._check(dev_handle)
        return dev_handle.board.configuration

    def set_interface_altsetting(self, dev_handle: _Handle, intf: int, altsetting: int) -> None:
        self._check(dev_handle)
        if (intf, altsetting) != (0, 0):
            raise usb_error("not_found")

    def claim_interface(self, dev_handle: _Handle, intf: int) -> None:
        self._check(dev_handle)
        if intf != INTERFACE.bInterfaceNumber:
            raise usb_error("not_found")
        if dev_handle.board.kernel_driver_active:
            raise usb_error("busy")
        dev_handle.claimed.add(intf)

    def release_interface(self, dev_handle: _Handle, intf: int) -> None:
        self._check(dev_handle)
        dev_handle.claimed.discard(intf)

    def is_kernel_driver_active(self, dev_handle: _Handle, intf: int) -> bool:
        self._check(dev_handle)
        return dev_handle.board.kernel_driver_active

    def detach_kernel_driver(self, dev_handle: _Handle, intf: int) -> None:
        self._check(dev_handle)
        dev_handle.board.kernel_driver_active = False

    def attach_kernel_driver(self, dev_handle: _Handle, intf: int) -> None:
        self._check(dev_handle)
        dev_handle.board.kernel_driver_active = True

    def clear_halt(self, dev_handle: _Handle, ep: int) -> None:
        self._check(dev_handle)

    def reset_device(self, dev_handle: _Handle) -> None:
        self._check(dev_handle)
        dev_handle.board.close()  # a bus reset restarts the firmware: not streaming

    @staticmethod
    def _check(dev_handle: _Handle) -> None:
        dev_handle.board.check(dev_handle.generation)

    # --- transfers -----------------------------------------------------------------------------

    def bulk_write(
        self, dev_handle: _Handle, ep: int, intf: int, data: array.array[int], timeout: int
    ) -> int:
        self._check(dev_handle)
        if ep != Endpoint.UNUSED_OUT:
            raise usb_error("pipe")
        return len(data)  # declared by the firmware, never read

    def bulk_read(self, dev_handle: _Handle, ep: int, intf: int, buff: array.array[int], timeout: int) -> int:
        self._check(dev_handle)
        if ep != Endpoint.DATA_IN:
            raise usb_error("pipe")
        data = dev_handle.board.read(dev_handle.generation, len(buff), timeout)
        buff[: len(data)] = array.array("B", data)
        return len(data)

    def ctrl_transfer(  # noqa: PLR0917  # IBackend's signature
        self,
        dev_handle: _Handle,
        bmRequestType: int,  # noqa: N803  # pyusb's parameter names
        bRequest: int,  # noqa: N803
        wValue: int,  # noqa: N803
        wIndex: int,  # noqa: N803
        data: array.array[int],
        timeout: int,
    ) -> int:
        self._check(dev_handle)
        kind = bmRequestType & _TYPE_MASK
        if not bmRequestType & _DIR_IN:
            # The firmware never looks at the direction bit: an OUT vendor request does what
            # its IN twin does (the reply is dropped).
            if kind == _TYPE_VENDOR and dev_handle.board.config.vendor_out_acts:
                dev_handle.board.vendor_in(dev_handle.generation, bRequest, wValue, wIndex)
            return len(data)
        if kind == _TYPE_VENDOR:
            reply = dev_handle.board.vendor_in(dev_handle.generation, bRequest, wValue, wIndex)
        elif kind == _TYPE_STANDARD:
            reply = self._standard_in(dev_handle, bRequest, wValue)
        else:
            raise usb_error("pipe")
        if len(reply) > len(data):
            if not _clipped_to_length(kind, bRequest, wValue):
                raise usb_error("overflow")  # the device sent more than wLength
            reply = reply[: len(data)]
        data[: len(reply)] = array.array("B", reply)
        return len(reply)

    def _standard_in(self, dev_handle: _Handle, request: int, value: int) -> bytes:
        board = dev_handle.board
        if request == _GET_STATUS:
            return b"\x00\x00"
        if request == _GET_CONFIGURATION:
            return bytes([board.configuration])
        if request != _GET_DESCRIPTOR:
            raise usb_error("pipe")
        kind, index = value >> 8, value & 0xFF
        if kind == DescriptorType.DEVICE:
            port = self._boards.index(board) + 1
            return DeviceDescriptor(bus=_BUS, address=board.address, port_number=port).to_bytes()
        if kind == DescriptorType.CONFIGURATION and index == 0:
            return CONFIGURATION.to_bytes()
        if kind == DescriptorType.STRING:
            strings = {
                StringIndex.LANGIDS: None,
                StringIndex.MANUFACTURER: MANUFACTURER,
                StringIndex.PRODUCT: PRODUCT,
                StringIndex.SERIAL: board.serial,
            }
            if index in strings:
                text = strings[StringIndex(index)]
                return langid_descriptor() if text is None else string_descriptor(text)
        raise usb_error("pipe")
