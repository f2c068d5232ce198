"""The recorder package's errors: one base, device errors also subclass the built-in they resemble."""

from __future__ import annotations

#: The udev rule that gives non-root users access to TakkTile boards (from `71-takktile.rules`).
TAKKTILE_UDEV_RULE = 'SUBSYSTEM=="usb", ATTR{idVendor}=="59e3", ATTR{idProduct}=="74c7", MODE="0666"'

#: Appended to "no board" and "permission denied" messages: what a user can do about it.
TAKKTILE_UDEV_HINT = (
    "Check that the board is plugged in and listed by `lsusb` as 59e3:74c7; to use it without "
    f"root, add the udev rule {TAKKTILE_UDEV_RULE} to /etc/udev/rules.d/71-takktile.rules, run "
    "`sudo udevadm control --reload-rules && sudo udevadm trigger` and replug the board."
)


class RecorderError(Exception):
    """Base of every error raised by the recorder package."""


class RecorderConfigError(RecorderError, ValueError):
    """A recorder or driver setting is invalid."""


class CalibrationError(RecorderError, ValueError):
    """Coefficients or a tare cannot be computed from the data given."""


class DeviceNotFoundError(RecorderError, ConnectionError):
    """No matching device is connected (or the USB library cannot see any)."""


class DevicePermissionError(RecorderError, PermissionError):
    """A device is present but the operating system denies access to it."""


class DeviceProtocolError(RecorderError, ConnectionError):
    """The device answered, but not as its protocol says (wrong reply length or value).

    A ConnectionError so that a reader thread treats it like a lost device and reconnects: a
    reconnect rescans the board, which is the fix when, say, a sensor dropped off the bus.
    """


class FrameLengthError(DeviceProtocolError):
    """A bulk data frame does not hold 4 bytes per alive sensor."""


class DeviceTimeoutError(RecorderError, TimeoutError):
    """The device did not answer within the timeout."""


class DeviceLostError(RecorderError, ConnectionError):
    """The device went away (unplugged, reset, or a USB error) while in use."""


class ReplayError(RecorderError, ValueError):
    """A trial cannot be replayed (a partial file, no raw streams, an output that exists, ...)."""
