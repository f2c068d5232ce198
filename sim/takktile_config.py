"""What an emulated TakkTile board is: its identity, its sensors, and how faithful its firmware is.

Every firmware behaviour is on by default, as the real board does it (docs/takktile-firmware.md
gives the firmware file each comes from); a test that needs a kinder board switches one off.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np

from sim.errors import SimConfigError
from sim.takktile_chips import alive_sensors
from sim.takktile_sources import ATMOSPHERE_KPA

TIMER_TICK_NS: Final = 8_000  # TCC0 at F_CPU/256 = 125 kHz
TIMER_TOP: Final = 1 << 15  # TCC0.PER as START writes it: a compare value above it never matches
SIGNATURE_BYTES: Final = 14  # XMEGA production signature LOTNUM0 .. COORDY1: 28 hex digits


def signature_serial(seed: int) -> str:
    """A serial as the firmware's USB stack makes it: 14 production-signature bytes, each as two
    upper-case hex digits, low nibble first."""
    signature = np.random.default_rng([seed, 0x5E71A1]).integers(0, 256, SIGNATURE_BYTES)
    return "".join(f"{b & 0xF:X}{b >> 4:X}" for b in signature.tolist())


@dataclass(frozen=True, kw_only=True)
class BoardConfig:
    """One emulated board. Fault settings default to a healthy board, firmware settings to the
    firmware as published (TakkTile-usb 7439576)."""

    serial: str = ""  # "" → a 28-hex-digit chip serial drawn from `seed`, as a real board has
    alive_map: tuple[int, ...] = (0x3F, 0x3F, 0, 0, 0, 0, 0, 0)  # rows 0 and 1: two fingertips
    fed_rows: tuple[int, ...] = (0,)  # rows whose columns 0..5 feel the source's taxels 0..5
    ambient_kpa: float = ATMOSPHERE_KPA  # what every other alive sensor feels
    seed: int = 0  # coefficients and noise; mixed with the serial so boards differ
    # The chips' coefficient registers, 8 bytes per alive sensor row-major ("": drawn from `seed`);
    # a replayed trial's board holds the trial's (sim/replay_trial.py)
    coefficient_bytes: bytes = b""
    noise_counts: float = 1.0  # Padc noise, standard deviation in counts
    temperature_noise_counts: float = 0.3
    hardware_version: str = "1.0"
    firmware_version: str = "sim-7439576"
    sensor_read_ns: int = 120_000  # I2C time to read one sensor
    pipe_packets: int = 8  # IN pipe: 8 x 64-byte buffers
    # Firmware behaviours (switch one off only for a test that needs a kinder board):
    hold_one_frame: bool = True  # the ISR waits until the host took the frame; False: a queue
    convert_ahead: bool = True  # a frame holds the conversion started when the last one went
    timer_top: int | None = TIMER_TOP  # compare values above it never fire; None: no limit
    coefficient_buffer_bug: bool = True  # the uint8 offset 40*row + 8*column (docs/hardware.md §1)
    failed_sensor_hangs: bool = True  # a NACKing sensor hangs the read loop; False: 4 zero bytes
    vendor_out_acts: bool = True  # host-to-device vendor requests are acted on like IN ones
    # Faults:
    failed_sensors: tuple[tuple[int, int], ...] = ()  # (row, column) failing since power-up's scan
    frame_extra_bytes: int = 0  # zero bytes appended to every frame (a misbehaving firmware)
    permission_denied: bool = False  # opening fails as without the udev rule
    kernel_driver_active: bool = False

    def __post_init__(self) -> None:
        if self.serial and (len(self.serial) > 126 or not self.serial.isprintable()):
            raise SimConfigError(f"serial must be 1..126 printable characters, got {self.serial!r}")
        if len(self.alive_map) != 8 or any(not 0 <= m < 64 for m in self.alive_map):
            raise SimConfigError(f"alive_map must be 8 bitmasks of 6 bits, got {self.alive_map!r}")
        if any(not 0 <= r < 8 for r in self.fed_rows):
            raise SimConfigError(f"fed_rows must be rows 0..7, got {self.fed_rows!r}")
        if not 15.0 <= self.ambient_kpa <= 200.0:
            raise SimConfigError(f"ambient_kpa must be 15..200 kPa, got {self.ambient_kpa}")
        if self.noise_counts < 0 or self.temperature_noise_counts < 0:
            raise SimConfigError("noise_counts and temperature_noise_counts must be >= 0")
        if self.sensor_read_ns <= 0 or self.pipe_packets < 1 or self.frame_extra_bytes < 0:
            raise SimConfigError("sensor_read_ns and pipe_packets must be > 0, frame_extra_bytes >= 0")
        if self.timer_top is not None and not 0 < self.timer_top <= 0xFFFF:
            raise SimConfigError(f"timer_top must be 1..65535 or None, got {self.timer_top}")
        if len(self.coefficient_bytes) not in (0, 8 * len(alive_sensors(self.alive_map))):
            raise SimConfigError(
                f"coefficient_bytes must hold 8 bytes per alive sensor, got {len(self.coefficient_bytes)}"
            )
        dead = [rc for rc in self.failed_sensors if rc not in alive_sensors(self.alive_map)]
        if dead:
            raise SimConfigError(f"failed_sensors {dead} are not alive in alive_map")

    @property
    def board_serial(self) -> str:
        """The serial the board reports: `serial`, or the chip serial drawn from `seed`."""
        return self.serial or signature_serial(self.seed)
