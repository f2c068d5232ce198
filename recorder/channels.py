"""Which barometers feed `/sync/sample`: one board row ("unit"), its 6 columns as channels 0..5.

The raw stream holds every alive barometer in row-major order (row 0..7, column 0..5), dead ones
skipped; a fingertip is one row of six. Channel c of the sync stream is column c of the unit row
(so channels 0 1 2 are the bottom row and 5 4 3 the top, as the fingertip is wired).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

from recorder.errors import RecorderConfigError

log = logging.getLogger(__name__)

ROWS = 8
COLUMNS = 6
FULL_ROW = (1 << COLUMNS) - 1


def check_alive_map(alive_map: Sequence[int]) -> None:
    if len(alive_map) != ROWS or any(not 0 <= m <= FULL_ROW for m in alive_map):
        raise RecorderConfigError(f"an alive map is 8 bitmasks of 6 bits, got {list(alive_map)!r}")


def default_unit(alive_map: Sequence[int]) -> int:
    """The first row whose six barometers are all alive."""
    check_alive_map(alive_map)
    for row, mask in enumerate(alive_map):
        if mask == FULL_ROW:
            return row
    alive = [r for r, m in enumerate(alive_map) if m]
    hint = f"rows with some alive barometers: {alive}" if alive else "no barometer answered"
    raise RecorderConfigError(
        f"the board has no row with all six barometers alive ({hint}); choose one with --unit N"
    )


def unit_channels(alive_map: Sequence[int], unit: int) -> list[int | None]:
    """For channels 0..5 (columns of row `unit`): the index into the raw arrays, None if dead."""
    check_alive_map(alive_map)
    if not 0 <= unit < ROWS:
        raise RecorderConfigError(f"--unit must be a row 0..7, got {unit}")
    if alive_map[unit] == 0:
        raise RecorderConfigError(f"row {unit} of the board has no alive barometer; choose another --unit")
    index = sum(bin(m).count("1") for m in alive_map[:unit])
    channels: list[int | None] = []
    for column in range(COLUMNS):
        if alive_map[unit] >> column & 1:
            channels.append(index)
            index += 1
        else:
            channels.append(None)
    dead = [c for c, i in enumerate(channels) if i is None]
    if dead:
        log.warning("row %d: barometers in columns %s are dead; their channels record NaN", unit, dead)
    return channels
