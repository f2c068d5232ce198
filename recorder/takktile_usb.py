"""The pyusb boundary of the TakkTile driver: protocol constants, board discovery, error translation.

Names follow the firmware (docs/hardware.md §1). pyusb is untyped; `UsbDevice` is the part of
`usb.core.Device` the driver uses, and every pyusb exception is translated here into the
recorder's device errors.
"""

from __future__ import annotations

import errno
import logging
from enum import IntEnum
from typing import Any, Final, Protocol

import usb.core
import usb.util

from recorder.errors import (
    TAKKTILE_UDEV_HINT,
    DeviceLostError,
    DeviceNotFoundError,
    DevicePermissionError,
    DeviceTimeoutError,
    RecorderError,
)

log = logging.getLogger(__name__)

TAKKTILE_VID: Final = 0x59E3
TAKKTILE_PID: Final = 0x74C7
ROWS: Final = 8
COLUMNS: Final = 6
EP_DATA_IN: Final = 0x81
INTERFACE: Final = 0
REQUEST_TYPE_VENDOR_IN: Final = 0xC0  # device-to-host | vendor | device
TIMER_TICK_NS: Final = 8_000  # the firmware's sampling timer counts at 125 kHz
PIPE_BYTES: Final = 512  # the board's IN pipe: 8 x 64-byte buffers (a kinder firmware queues there)
TIMER_TOP: Final = 1 << 15  # START sets the counter's top here: a larger compare value never fires
START_WINDEX: Final = 0xFF  # any non-zero wIndex starts sampling; the vendor library sends 0xFF


class VendorRequest(IntEnum):
    """bRequest of the firmware's vendor requests (docs/hardware.md §1)."""

    INFO = 0x00  # wIndex 0: hardware version, 1: firmware version
    SCAN = 0x5C  # alive bitmap, one byte per row
    GET_CALIBRATION = 0x6C  # wValue column, wIndex row: 8 coefficient bytes
    CONFIGURE_TIMER = 0xC7  # wValue CCA, wIndex != 0 start / 0 stop


class UsbDevice(Protocol):
    """The part of `usb.core.Device` this driver uses."""

    @property
    def serial_number(self) -> str | None: ...

    def ctrl_transfer(  # noqa: PLR0917  # pyusb's signature
        self,
        bmRequestType: int,  # noqa: N803  # pyusb's names
        bRequest: int,  # noqa: N803
        wValue: int = 0,  # noqa: N803
        wIndex: int = 0,  # noqa: N803
        data_or_wLength: int | None = None,  # noqa: N803
        timeout: int | None = None,
    ) -> Any: ...

    def read(self, endpoint: int, size_or_buffer: int, timeout: int | None = None) -> Any: ...

    def set_configuration(self, configuration: int | None = None) -> None: ...

    def is_kernel_driver_active(self, interface: int) -> bool: ...

    def detach_kernel_driver(self, interface: int) -> None: ...


def find_boards(backend: Any = None) -> list[tuple[str, UsbDevice]]:
    """Every connected TakkTile board as (serial, device), sorted by serial."""
    try:
        found = usb.core.find(find_all=True, idVendor=TAKKTILE_VID, idProduct=TAKKTILE_PID, backend=backend)
        devices = list(found)
    except usb.core.NoBackendError as exc:
        raise DeviceNotFoundError(
            "No TakkTile board can be found: pyusb has no USB backend (libusb-1.0 is not "
            "installed). Install it (Debian/Ubuntu: `sudo apt install libusb-1.0-0`), or use "
            "the emulated board (`takktile://sim`)."
        ) from exc
    boards = [(_serial_of(d), d) for d in devices]
    return sorted(boards, key=lambda b: b[0])


def _serial_of(dev: Any) -> str:
    where = f"bus {dev.bus} address {dev.address}"
    try:
        serial = dev.serial_number
    except (usb.core.USBError, ValueError) as exc:
        # Without access pyusb cannot read the language ids and says ValueError("... no langid")
        if isinstance(exc, ValueError) or exc.errno == errno.EACCES:
            raise DevicePermissionError(
                f"A TakkTile board was found at {where} but opening it was denied. " + TAKKTILE_UDEV_HINT
            ) from exc
        raise DeviceLostError(f"The TakkTile board at {where} did not answer: {exc}") from exc
    return str(serial or "")


def usb_failure(exc: usb.core.USBError, label: str, doing: str) -> RecorderError:
    """Translate a pyusb error into the recorder's device errors."""
    if isinstance(exc, usb.core.USBTimeoutError):
        return DeviceTimeoutError(f"{label} did not answer {doing} in time.")
    if exc.errno == errno.EACCES:
        return DevicePermissionError(f"{label}: access denied while {doing}. {TAKKTILE_UDEV_HINT}")
    if exc.errno == errno.EBUSY:
        return DeviceLostError(
            f"{label} is busy while {doing}: another program (a second recorder, the ROS node) "
            "holds it. Stop that program and retry."
        )
    return DeviceLostError(
        f"{label} failed while {doing}: {exc.strerror or exc} (errno {exc.errno}). Check its USB "
        "cable; reconnect() opens it again once it is back."
    )


def dispose(dev: Any) -> None:
    try:
        usb.util.dispose_resources(dev)
    except usb.core.USBError as exc:
        log.debug("TakkTile: releasing the device failed: %s", exc)
