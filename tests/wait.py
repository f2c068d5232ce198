"""Waiting for a state instead of sleeping for it: on a loaded machine a fixed sleep is either
too short (the test fails) or, everywhere else, too long (the suite crawls)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")

#: A deadline, not an expected duration: a quiet machine returns in milliseconds, and one running
#: a second test suite beside this one can starve a process for seconds.
DEFAULT_TIMEOUT_S = 20.0


def wait_until(
    condition: Callable[[], T | None], *, what: str, timeout: float = DEFAULT_TIMEOUT_S, poll_s: float = 0.005
) -> T:
    """Poll `condition` until it returns something true and return that; at the deadline, one
    last look, then `AssertionError` naming `what` and the last value seen."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() >= deadline:
            break
        time.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what} (last: {value!r})")
