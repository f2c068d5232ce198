"""`slipkit info` and `slipkit recover` as a user runs them, including every bad input."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from mcap.writer import Writer

from sim.synthetic import SyntheticTrial, write_synthetic_trial
from tests.cli import assert_clean_error, slipkit


@pytest.fixture(scope="module")
def trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_trial(
        tmp_path_factory.mktemp("t") / "trial.mcap",
        SyntheticTrial(duration_s=4.0, raw_streams=True),
    )


def test_version_and_help() -> None:
    result = slipkit("--version")
    assert result.code == 0 and result.out.startswith("slipkit ")
    result = slipkit("--help")
    assert result.code == 0 and "info" in result.out and "recover" in result.out


def test_info_reports_rates_metadata_and_health(trial: Path) -> None:
    result = slipkit("info", "--json", str(trial))
    assert result.code == 0, result.err
    (summary,) = json.loads(result.out)
    assert summary["health"] == "finished" and summary["crc"] == "ok"
    sync = next(t for t in summary["topics"] if t["topic"] == "/sync/sample")
    assert sync["messages"] == 400 and sync["rate_median_hz"] == pytest.approx(100.0)
    assert sync["gaps"] == 0
    assert summary["metadata"]["trial"]["trial_id"] == "trial"
    text = slipkit("info", str(trial))
    assert text.code == 0 and "/takktile/raw" in text.out and "health: finished" in text.out


def test_recover_a_truncated_trial(trial: Path, tmp_path: Path) -> None:
    data = trial.read_bytes()
    partial = tmp_path / "cut.mcap.partial"
    partial.write_bytes(data[: len(data) * 2 // 3])
    result = slipkit("recover", str(partial))
    assert result.code == 3, result.err  # the torn tail is lost, everything before it kept
    assert result.out.startswith("recovered ") and "cut.mcap" in result.out
    info = json.loads(slipkit("info", "--json", str(tmp_path / "cut.mcap")).out)[0]
    assert info["health"] == "recovered"
    again = slipkit("recover", str(partial))
    assert_clean_error(again, "already exists")
    elsewhere = slipkit("recover", str(partial), "-o", str(tmp_path / "missing" / "x.mcap"))
    assert_clean_error(elsewhere, "output directory")


def test_recover_exit_codes(tmp_path: Path, trial: Path) -> None:
    data = trial.read_bytes()
    header_only = tmp_path / "h.mcap.partial"
    header_only.write_bytes(data[:40])
    assert slipkit("recover", str(header_only)).code == 1
    intact = tmp_path / "whole.mcap.partial"
    intact.write_bytes(data)
    assert slipkit("recover", str(intact), "-o", str(tmp_path / "whole-out.mcap")).code == 0


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _other_profile(path: Path, profile: str, with_trial: bool) -> Path:
    with path.open("wb") as f:
        writer: Any = Writer(f)
        writer.start(profile=profile, library="test")
        if with_trial:
            writer.add_metadata("other", {"k": "v"})
        writer.finish()
    return path


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda d: d / "missing.mcap", "no such file"),
        (lambda d: d, "is a directory"),
        (lambda d: _write(d / "empty.mcap", b""), "empty file"),
        (lambda d: _write(d / "noise.mcap", bytes(range(256)) * 8), "not an MCAP file"),
        (lambda d: _other_profile(d / "ros1.mcap", "ros1", True), "not a slipkit trial"),
        (lambda d: _other_profile(d / "bare.mcap", "ros2", False), "no 'trial' metadata"),
    ],
)
def test_bad_inputs_get_one_line_errors(tmp_path: Path, make: object, match: str) -> None:
    path = make(tmp_path)  # type: ignore[operator]
    assert_clean_error(slipkit("info", str(path)), match)
    if match not in ("not a slipkit trial", "no 'trial' metadata"):
        assert_clean_error(slipkit("recover", str(path), "-o", str(tmp_path / "out.mcap")), match)
