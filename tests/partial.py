"""What a recording in progress has flushed so far: the readiness a test waits for before it
signals, kills or stalls the recorder (a fixed sleep guesses it, and a loaded machine makes the
guess wrong)."""

from __future__ import annotations

from pathlib import Path

from schemas import topics
from schemas.errors import TrialError
from schemas.recover import recover


def flushed(partial: Path, scratch: Path, topic: str = topics.SYNC_SAMPLE) -> int:
    """Messages on `topic` that `partial` holds now (recovered into the file `scratch`); 0 while it
    does not exist or holds no complete chunk yet."""
    if not partial.exists():
        return 0
    try:
        report = recover(partial, scratch, overwrite=True)
    except (TrialError, OSError):  # nothing flushed yet, or the file went away (finished)
        return 0
    return report.per_topic.get(topic, 0)
