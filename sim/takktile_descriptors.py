"""The TakkTile board on the wire: USB descriptors (docs/hardware.md §1) and libusb-style errors.

The descriptor dataclasses carry the attribute names pyusb's `usb.core` reads from a backend's
descriptor objects (USB spelling, hence camelCase), and pack to the bytes GET_DESCRIPTOR returns.
The error helpers raise what pyusb's libusb1 backend raises for the same condition, so a driver
sees identical exceptions from the emulated board and a real one.
"""

# ruff: noqa: N815

from __future__ import annotations

import errno
import struct
from dataclasses import dataclass, field, fields
from enum import IntEnum
from typing import Any, ClassVar, Final, Literal, cast

import usb.core

TAKKTILE_VID: Final = 0x59E3
TAKKTILE_PID: Final = 0x74C7
MANUFACTURER: Final = "The Biorobotics Lab\x00"  # USB_STRING_LEN(20) of 19 letters: the NUL goes too
PRODUCT: Final = "TakkTile"
LANGID_EN_US: Final = 0x0409
MAX_PACKET_BYTES: Final = 64  # EP0 and EP 0x81
SPEED_FULL: Final = 2  # usb.util.SPEED_FULL


class DescriptorType(IntEnum):
    """bDescriptorType values (USB 2.0 §9.4)."""

    DEVICE = 0x01
    CONFIGURATION = 0x02
    STRING = 0x03
    INTERFACE = 0x04
    ENDPOINT = 0x05


class StringIndex(IntEnum):
    """String descriptor indices of the firmware."""

    LANGIDS = 0
    MANUFACTURER = 1
    PRODUCT = 2
    SERIAL = 0xDC  # USE_INTERNAL_SERIAL of the USB-XMEGA stack: the chip's production signature


class Endpoint(IntEnum):
    """Endpoint addresses of interface 0."""

    DATA_IN = 0x81  # bulk IN: every sensor frame
    UNUSED_OUT = 0x02  # bulk OUT: declared, unused


class _Wire:
    """A descriptor whose first dataclass fields, in declaration order, are its bytes on the wire,
    packed with `WIRE_FORMAT` (one struct code per field); later fields are pyusb's extras."""

    WIRE_FORMAT: ClassVar[str]

    def to_bytes(self) -> bytes:
        count = len(self.WIRE_FORMAT) - 1  # after the byte-order mark
        names = [f.name for f in fields(cast(Any, self))][:count]
        return struct.pack(self.WIRE_FORMAT, *(getattr(self, name) for name in names))


@dataclass(frozen=True, kw_only=True)
class DeviceDescriptor(_Wire):
    """The 18-byte device descriptor plus the bus position libusb reports beside it."""

    WIRE_FORMAT: ClassVar[str] = "<BBHBBBBHHHBBBB"
    bLength: int = 18
    bDescriptorType: int = DescriptorType.DEVICE
    bcdUSB: int = 0x0110
    bDeviceClass: int = 0xFF  # vendor specific
    bDeviceSubClass: int = 0
    bDeviceProtocol: int = 0
    bMaxPacketSize0: int = MAX_PACKET_BYTES
    idVendor: int = TAKKTILE_VID
    idProduct: int = TAKKTILE_PID
    bcdDevice: int = 0x0200
    iManufacturer: int = StringIndex.MANUFACTURER
    iProduct: int = StringIndex.PRODUCT
    iSerialNumber: int = StringIndex.SERIAL
    bNumConfigurations: int = 1
    bus: int
    address: int
    port_number: int
    speed: int = SPEED_FULL

    @property
    def port_numbers(self) -> tuple[int, ...]:
        return (self.port_number,)


@dataclass(frozen=True, kw_only=True)
class EndpointDescriptor(_Wire):
    WIRE_FORMAT: ClassVar[str] = "<BBBBHB"
    bLength: int = 7
    bDescriptorType: int = DescriptorType.ENDPOINT
    bEndpointAddress: int
    bmAttributes: int = 0x02  # bulk
    wMaxPacketSize: int
    bInterval: int = 0
    bRefresh: int = 0
    bSynchAddress: int = 0
    extra_descriptors: list[int] = field(default_factory=list)


ENDPOINTS: Final = (
    EndpointDescriptor(bEndpointAddress=Endpoint.DATA_IN, wMaxPacketSize=MAX_PACKET_BYTES),
    EndpointDescriptor(bEndpointAddress=Endpoint.UNUSED_OUT, wMaxPacketSize=32),
)


@dataclass(frozen=True, kw_only=True)
class InterfaceDescriptor(_Wire):
    WIRE_FORMAT: ClassVar[str] = "<BBBBBBBBB"
    bLength: int = 9
    bDescriptorType: int = DescriptorType.INTERFACE
    bInterfaceNumber: int = 0
    bAlternateSetting: int = 0
    bNumEndpoints: int = len(ENDPOINTS)
    bInterfaceClass: int = 0xFF
    bInterfaceSubClass: int = 0
    bInterfaceProtocol: int = 0
    iInterface: int = 0
    extra_descriptors: list[int] = field(default_factory=list)


INTERFACE: Final = InterfaceDescriptor()


@dataclass(frozen=True, kw_only=True)
class ConfigurationDescriptor(_Wire):
    WIRE_FORMAT: ClassVar[str] = "<BBHBBBBB"
    bLength: int = 9
    bDescriptorType: int = DescriptorType.CONFIGURATION
    wTotalLength: int = 9 + 9 + 7 * len(ENDPOINTS)
    bNumInterfaces: int = 1
    bConfigurationValue: int = 1
    iConfiguration: int = 0
    bmAttributes: int = 0x80  # bus powered
    bMaxPower: int = 250  # 2 mA units: 500 mA
    extra_descriptors: list[int] = field(default_factory=list)

    def to_bytes(self) -> bytes:
        """The whole configuration: itself, the interface and its endpoints, as the wire sends."""
        return super().to_bytes() + INTERFACE.to_bytes() + b"".join(e.to_bytes() for e in ENDPOINTS)


CONFIGURATION: Final = ConfigurationDescriptor()


def string_descriptor(text: str) -> bytes:
    """A STRING descriptor: bLength, bDescriptorType, UTF-16LE text."""
    body = text.encode("utf-16-le")
    return bytes([2 + len(body), DescriptorType.STRING]) + body


def langid_descriptor() -> bytes:
    """String descriptor 0: the supported LANGIDs (US English only)."""
    return bytes([4, DescriptorType.STRING]) + struct.pack("<H", LANGID_EN_US)


# libusb error codes and strings (as pyusb's libusb1 backend reports them).
_LIBUSB_ERRORS: Final[dict[str, tuple[int, str, int]]] = {
    "access": (-3, "Access denied (insufficient permissions)", errno.EACCES),
    "no_device": (-4, "No such device (it may have been disconnected)", errno.ENODEV),
    "not_found": (-5, "Entity not found", errno.ENOENT),
    "busy": (-6, "Resource busy", errno.EBUSY),
    "timeout": (-7, "Operation timed out", errno.ETIMEDOUT),
    "overflow": (-8, "Overflow", errno.EOVERFLOW),
    "pipe": (-9, "Pipe error", errno.EPIPE),
}


UsbErrorKind = Literal["access", "no_device", "not_found", "busy", "timeout", "overflow", "pipe"]


def usb_error(kind: UsbErrorKind) -> usb.core.USBError:
    """The exception libusb1 raises for `kind`: access, no_device, not_found, busy, overflow, pipe
    (a request the device STALLs) or timeout (a `usb.core.USBTimeoutError`)."""
    code, text, number = _LIBUSB_ERRORS[kind]
    cls = usb.core.USBTimeoutError if kind == "timeout" else usb.core.USBError
    return cls(text, code, number)
