"""`with x:` for everything that opens and closes: trial readers, drivers, arm links, emulator clients."""

from __future__ import annotations

from abc import ABC, abstractmethod
from types import TracebackType
from typing import Self


class ClosesOnExit(ABC):
    """Closes on leaving a `with` block, also when the block raises; entering returns the object."""

    @abstractmethod
    def close(self) -> None:
        """Release what the object holds; called on every exit, so it must be idempotent."""

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class ConnectsOnEnter(ClosesOnExit):
    """A connection: `connect()` on entering a `with` block, `close()` on leaving it."""

    @abstractmethod
    def connect(self) -> None:
        """Open the connection."""

    def __enter__(self) -> Self:
        self.connect()
        return self
