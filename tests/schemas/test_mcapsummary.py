"""The struct-parsed summary equals the mcap library's; anything odd is left to the library."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import SeekingReader

from schemas.mcapsummary import read_summary
from schemas.reader import TrialReader
from sim.synthetic_phases import TrialSpec, slide, static, write_trial


@pytest.fixture(scope="module")
def trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    spec = TrialSpec(trial_id="summary", phases=[static(300), slide(600, 0.05, 45.0)], with_maneuver=True)
    return write_trial(tmp_path_factory.mktemp("summary"), spec)


def test_the_summary_equals_the_librarys(trial: Path) -> None:
    with trial.open("rb") as f:
        ours = read_summary(f, trial.stat().st_size)
        f.seek(0)
        theirs = SeekingReader(f).get_summary()
    assert ours is not None and theirs is not None
    assert len(ours.chunk_indexes) > 10
    assert ours.chunk_indexes == theirs.chunk_indexes
    assert ours.channels == theirs.channels and ours.schemas == theirs.schemas
    assert ours.statistics == theirs.statistics
    assert ours.metadata_indexes == theirs.metadata_indexes
    assert ours.attachment_indexes == theirs.attachment_indexes
    with TrialReader(trial) as reader:
        assert reader.trial.trial_id == "summary" and reader.frame("/sync/sample").height == 900


def test_a_damaged_summary_is_left_to_the_library(trial: Path, tmp_path: Path) -> None:
    data = bytearray(trial.read_bytes())
    with trial.open("rb") as f:
        summary = read_summary(f, len(data))
    assert summary is not None
    # Walk the summary section's records to its first chunk index, and cut its length short.
    at = int.from_bytes(data[-8 - 29 + 9 : -8 - 29 + 17], "little")  # the footer's summary start
    while data[at] != 0x08:
        at += 9 + int.from_bytes(data[at + 1 : at + 9], "little")
    data[at + 1 : at + 9] = (5).to_bytes(8, "little")
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    with damaged.open("rb") as f:
        assert read_summary(f, len(data)) is None
    truncated = tmp_path / "short.mcap"
    truncated.write_bytes(bytes(data[:20]))
    with truncated.open("rb") as f:
        assert read_summary(f, 20) is None
    # The library reads fields regardless of the declared length and accepts the file: the
    # reader, left to it, sees what it always saw.
    with damaged.open("rb") as f:
        theirs = SeekingReader(f).get_summary()
    assert theirs is not None and theirs.chunk_indexes == summary.chunk_indexes
    with TrialReader(damaged) as reader:
        assert reader.frame("/sync/sample").height == 900
