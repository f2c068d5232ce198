"""Issue 13, items 8, 9, 12, 13 (the all-zeros file) and 14 (wrong-typed metadata): data that is not
what it claims is read correctly or refused, replayed as a user runs the commands.

8. A trial whose /sync/sample schema has the two zeroed-pressure fields in another order is read by
   its own definition (export and export-bag), one lacking a field is refused.
9. A chunk failing its CRC (forces set to 50 N) fails `info` and `export --strict`; the default
   export leaves the chunk out and says so in the card.
12. A symlink at NAME.mcap.recovering (or NAME.mcap.partial) is refused, its target untouched.
13. An MCAP magic then 100 MB of zeros is given up on at once (it took 87 s).
14. `calibration.barometers = 5` and other wrong-typed metadata are one `error:` line.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from rosbags.highlevel import AnyReader

from schemas import topics
from schemas.errors import TrialError, TrialExistsError, TrialFormatError
from schemas.metadata import TrialInfo
from schemas.reader import TrialReader
from schemas.recover import NothingRecoverableError, recover
from schemas.scan import MAGIC
from schemas.summary import summarize
from schemas.writer import TrialWriter
from tests.faults.conftest import SAMPLES as PLAIN_SAMPLES
from tests.faults.conftest import Trials
from tests.faults.procs import Result, assert_clean_error, digests, slipkit_many
from tests.faults.trialfiles import (
    COUNTS,
    FORCE_N,
    KPA_PER_COUNT,
    SAMPLES,
    chunk_spans,
    messages_in_chunk,
    padded,
    swapped_definition,
    with_forces_50n,
    without_field,
    write_layout_trial,
)

KPA = -COUNTS * KPA_PER_COUNT  # 37.8: what a zeroed-kPa column must hold (counts are -300)
ZEROS = 100_000_000
FAST_S = 1.0  # "well under a second" for giving up on 100 MB of zeros (it took 87 s)


def _parquet(root: Path, table: str) -> pl.DataFrame:
    files = sorted((root / table).rglob("*.parquet"))
    assert files, f"no {table} table under {root}"
    return pl.concat([pl.read_parquet(f) for f in files], how="diagonal_relaxed")


def _ok(result: Result) -> None:
    assert result.code == 0 and "Traceback" not in result.err, str(result)


# -- 8. another layout of /sync/sample ---------------------------------------------------------


@pytest.fixture(scope="module")
def layouts(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Directories of one trial each: today's layout, the swapped one, one lacking a field."""
    root = tmp_path_factory.mktemp("layouts")
    made = {}
    for name, definition in (
        ("today", None),
        ("old", swapped_definition()),
        ("lacking", without_field("pressure_zeroed_counts")),
    ):
        (root / name).mkdir()
        made[name] = write_layout_trial(root / name / f"{name}.mcap", definition)
    return made


def test_item8_an_old_layout_is_decoded_by_its_own_definition(layouts: dict[str, Path]) -> None:
    with TrialReader(layouts["today"]) as reader:
        today = reader.frame(topics.SYNC_SAMPLE)
    with TrialReader(layouts["old"]) as reader:
        old = reader.frame(topics.SYNC_SAMPLE)
        old_generic = reader.frame(topics.SYNC_SAMPLE, vectorised=False)
        _, message = next(reader.messages(topics.SYNC_SAMPLE))
    assert np.allclose(old.get_column("pressure_zeroed_kpa_0").to_numpy()[:10], KPA)
    assert np.allclose(old.get_column("pressure_zeroed_counts_0").to_numpy()[:10], COUNTS)
    assert old.columns == today.columns  # today's columns, whatever order the file's fields had
    assert old.equals(today) and old_generic.equals(today)
    assert message.pressure_zeroed_kpa[0] == pytest.approx(KPA)


def test_item8_export_and_export_bag_read_the_old_layout_correctly(
    layouts: dict[str, Path], tmp_path: Path
) -> None:
    old = layouts["old"]
    before = digests([old])
    (tmp_path / "bags").mkdir()
    export, bag = slipkit_many(
        [
            ["export", str(old.parent), "-o", str(tmp_path / "ds"), "--window", "50"],
            ["export-bag", str(old), "-o", str(tmp_path / "bags")],
        ]
    )
    _ok(export)
    _ok(bag)
    assert digests([old]) == before
    samples = _parquet(tmp_path / "ds", "samples")
    assert samples.height == SAMPLES
    kpa = samples.select(f"pressure_zeroed_kpa_{i}" for i in range(6)).to_numpy()
    counts = samples.select(f"pressure_zeroed_counts_{i}" for i in range(6)).to_numpy()
    assert np.allclose(kpa, -counts * KPA_PER_COUNT), "kPa and counts swapped in the export"
    assert np.all(counts[: SAMPLES // 2] == COUNTS)
    # The bag carries the file's own definition, so a ROS tool decodes the fields it names.
    with AnyReader([tmp_path / "bags" / "old"]) as reader:
        (connection,) = reader.connections
        assert connection.msgdef.data == swapped_definition()
        _, _, raw = next(iter(reader.messages(connections=[connection])))
        message = reader.deserialize(raw, connection.msgtype)
    assert message.pressure_zeroed_kpa[0] == pytest.approx(KPA)
    assert message.pressure_zeroed_counts[0] == pytest.approx(COUNTS)


def test_item8_a_definition_lacking_a_field_is_refused(layouts: dict[str, Path], tmp_path: Path) -> None:
    lacking = layouts["lacking"]
    results = slipkit_many(
        [["export", "--strict", str(lacking.parent), "-o", str(tmp_path / "ds")], ["info", str(lacking)]]
    )
    for result in results:
        assert_clean_error(result, "lacks today's field(s) pressure_zeroed_counts")
    assert not (tmp_path / "ds").exists()
    with TrialReader(lacking) as reader, pytest.raises(TrialError, match="lacks today's field"):
        reader.frame(topics.SYNC_SAMPLE)  # what `view` and `label` read


# -- 9. a chunk failing its CRC ------------------------------------------------------------------


@pytest.fixture(scope="module")
def crc_damaged(base_trials: Trials, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int, int]:
    """(a directory holding one trial whose 4th chunk has its forces set to 50 N, that chunk's
    offset, its /sync/sample messages)."""
    folder = tmp_path_factory.mktemp("crc") / "trials"
    folder.mkdir()
    data, offset, _ = with_forces_50n(base_trials["plain"], 3)
    (folder / "damaged.mcap").write_bytes(data)
    held = messages_in_chunk(base_trials["plain"], offset, topics.SYNC_SAMPLE)
    assert held > 0
    return folder, offset, held


def test_item9_a_crc_failure_fails_info_and_strict_export(
    crc_damaged: tuple[Path, int, int], tmp_path: Path
) -> None:
    folder, offset, _ = crc_damaged
    trial = folder / "damaged.mcap"
    before = digests([folder])
    (tmp_path / "bags").mkdir()
    info, strict, bag = slipkit_many(
        [
            ["info", str(trial)],
            ["export", "--strict", str(folder), "-o", str(tmp_path / "ds")],
            ["export-bag", str(trial), "-o", str(tmp_path / "bags")],
        ]
    )
    chunks = len(chunk_spans(trial.read_bytes()))
    assert_clean_error(info, f"the chunk at byte {offset}")
    assert "fails its CRC" in info.err and f"crc: failed (1 of {chunks} chunks)" in info.out
    assert_clean_error(strict, f"the chunk at byte {offset}")
    assert "strict mode" in strict.err and not (tmp_path / "ds").exists()
    assert_clean_error(bag, "fails its CRC")
    assert list((tmp_path / "bags").iterdir()) == []  # no half-written bag left behind
    with TrialReader(trial) as reader, pytest.raises(TrialFormatError, match="fails its CRC"):
        reader.frame(topics.SYNC_SAMPLE)  # what `view` and `label` read
    assert digests([folder]) == before


def test_item9_the_default_export_leaves_the_damaged_chunk_out(
    crc_damaged: tuple[Path, int, int], tmp_path: Path
) -> None:
    folder, offset, left_out = crc_damaged
    (result,) = slipkit_many([["export", str(folder), "-o", str(tmp_path / "ds"), "--window", "20"]])
    _ok(result)
    card = json.loads((tmp_path / "ds" / "card.json").read_text())
    (entry,) = card["damaged_chunks"]
    assert entry["file"] == "damaged.mcap" and f"the chunk at byte {offset}" in entry["chunk"]
    assert "fails its CRC" in entry["chunk"] and f"{left_out} {topics.SYNC_SAMPLE}" in entry["chunk"]
    assert f"the chunk at byte {offset}" in (tmp_path / "ds" / "README.md").read_text()
    samples = _parquet(tmp_path / "ds", "samples")
    assert samples.height == PLAIN_SAMPLES - left_out
    assert samples.get_column("tcp_force_2").max() == FORCE_N  # none of the 50 N forces


# -- 12. no-follow, exclusive creation -----------------------------------------------------------


def test_item12_recover_refuses_a_symlink_at_recovering(base_trials: Trials, tmp_path: Path) -> None:
    plain = base_trials["plain"]
    partial = tmp_path / "kept.mcap.partial"
    partial.write_bytes(plain[: len(plain) // 2])
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    (tmp_path / "kept.mcap.recovering").symlink_to(victim)
    (result,) = slipkit_many([["recover", str(partial)]])
    assert_clean_error(result, "kept.mcap.recovering already exists (a symbolic link)")
    assert victim.read_text() == "precious\n"
    assert (tmp_path / "kept.mcap.recovering").is_symlink()  # refused, not removed or replaced
    assert not (tmp_path / "kept.mcap").exists()
    # A dangling link must not create its target either.
    (tmp_path / "kept.mcap.recovering").unlink()
    (tmp_path / "kept.mcap.recovering").symlink_to(tmp_path / "nowhere.txt")
    with pytest.raises(TrialExistsError, match="symbolic link"):
        recover(partial)
    assert not (tmp_path / "nowhere.txt").exists() and not (tmp_path / "kept.mcap").exists()


def test_item12_the_writer_refuses_a_symlink_at_partial(tmp_path: Path) -> None:
    victim = tmp_path / "victim.txt"
    for target in (victim, tmp_path / "nowhere.txt"):
        path = tmp_path / f"{target.stem}.mcap"
        (tmp_path / f"{target.stem}.mcap.partial").symlink_to(target)
        victim.write_text("precious\n")
        with pytest.raises(TrialExistsError, match=r"\.partial .*symbolic link"):
            TrialWriter(path, trial=TrialInfo(trial_id=target.stem)).open()
        assert victim.read_text() == "precious\n" and not (tmp_path / "nowhere.txt").exists()
        assert not path.exists()


# -- 13. a file of padding -------------------------------------------------------------------


def _timed(call: Callable[[], object]) -> tuple[float, BaseException | None]:
    started = time.perf_counter()
    try:
        call()
    except (TrialError, OSError) as exc:
        return time.perf_counter() - started, exc
    return time.perf_counter() - started, None


def test_item13_magic_then_zeros_is_given_up_on_at_once(tmp_path: Path) -> None:
    zeros = padded(MAGIC, tmp_path / "zeros.mcap", ZEROS)
    seconds, error = _timed(lambda: summarize(zeros))
    assert seconds < FAST_S, f"info took {seconds:.2f} s on 100 MB of zeros"
    assert isinstance(error, TrialFormatError) and "zero bytes from byte 8" in str(error)
    seconds, error = _timed(lambda: recover(zeros))
    assert seconds < FAST_S, f"recover took {seconds:.2f} s on 100 MB of zeros"
    assert isinstance(error, NothingRecoverableError) and "zero bytes" in str(error)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["zeros.mcap"]
    (result,) = slipkit_many([["info", str(zeros)]], timeout=30)
    assert_clean_error(result, "zero bytes from byte 8")


def test_item13_a_partial_trial_then_zeros_recovers_what_came_before(
    base_trials: Trials, tmp_path: Path
) -> None:
    plain = base_trials["plain"]
    spans = chunk_spans(plain)
    cut = spans[len(spans) // 2][0]  # the records before a chunk, then zeros where it was
    partial = padded(plain[:cut], tmp_path / "zeroed.mcap.partial", ZEROS)
    seconds, error = _timed(lambda: summarize(partial))
    assert error is None and seconds < FAST_S, f"info took {seconds:.2f} s ({error})"
    started = time.perf_counter()
    report = recover(partial)
    assert time.perf_counter() - started < FAST_S + 1.0  # rewriting the messages is most of it
    assert report.messages > 0 and not report.complete and report.dropped_bytes >= ZEROS
    assert f"zero bytes from byte {cut} on" in report.reason
    with TrialReader(tmp_path / "zeroed.mcap") as reader:
        assert reader.frame(topics.SYNC_SAMPLE).height > 0


# -- 14. wrong-typed metadata ------------------------------------------------------------------


WRONG_TYPED = {
    "barometers": ({("calibration", "barometers"): "5"}, "calibration.barometers must be a list"),
    "alive": ({("rig", "alive_map"): "[1.5, 0, 0, 0, 0, 0, 0, 0]"}, "rig.alive_map[0] must be an integer"),
    "material": ({("trial", "material"): "5"}, "trial.material must be a string, got 5"),
    "rate": ({("rig", "frame_rate_hz"): '"100"'}, 'rig.frame_rate_hz must be a number, got "100"'),
}


def test_item14_wrong_typed_metadata_is_one_error_line(tmp_path: Path) -> None:
    trials = {}
    for name, (overrides, _) in WRONG_TYPED.items():
        (tmp_path / name).mkdir()
        trials[name] = write_layout_trial(tmp_path / name / f"{name}.mcap", overrides=overrides)
    software = write_layout_trial(tmp_path / "software.mcap", overrides={("software", "configuration"): "5"})
    info, view, strict, label, info_software = slipkit_many(
        [
            ["info", str(trials["barometers"]), str(trials["rate"])],
            ["view", str(trials["alive"]), "--save", str(tmp_path / "a.rrd")],
            ["export", "--strict", str(tmp_path), "-o", str(tmp_path / "ds")],
            ["label", str(trials["material"])],
            ["info", str(software)],
        ]
    )
    assert_clean_error(info, WRONG_TYPED["barometers"][1])
    assert WRONG_TYPED["rate"][1] in info.err  # both files named on the one line
    assert_clean_error(view, WRONG_TYPED["alive"][1])
    assert_clean_error(strict, "strict mode")
    for name in ("alive", "material", "rate"):
        assert WRONG_TYPED[name][1] in strict.err
    assert_clean_error(label, WRONG_TYPED["material"][1])
    # An informational record (nothing is computed from it) is a warning, not a failure.
    _ok(info_software)
    assert "warning: " in info_software.err
    assert "software.configuration must be an object" in info_software.err
    assert not (tmp_path / "a.rrd").exists() and not (tmp_path / "ds").exists()


def test_item14_the_reader_names_the_wrong_typed_field(tmp_path: Path) -> None:
    path = write_layout_trial(tmp_path / "t.mcap", overrides={("calibration", "barometers"): "[5]"})
    with TrialReader(path) as reader, pytest.raises(TrialError, match=r"calibration\.barometers\[0\]"):
        _ = reader.calibration
