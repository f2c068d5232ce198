"""`slipkit mark` as a user runs it: one line per trial, one `error:` line for what it refuses, and
`slipkit info` showing the review."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from schemas.trial import TrialReader
from sim.synthetic import SyntheticTrial, write_synthetic_trial
from tests.cli import assert_clean_error, slipkit


@pytest.fixture
def trials(tmp_path: Path) -> list[Path]:
    return [write_synthetic_trial(tmp_path / f"{n}.mcap", SyntheticTrial(duration_s=1.0)) for n in "ab"]


def test_mark_prints_one_line_per_trial_and_info_shows_it(trials: list[Path]) -> None:
    a, b = trials
    result = slipkit("mark", str(a), str(b), "--bad", "--note", "slid off the edge")
    assert result.code == 0, result
    assert result.out.splitlines() == [
        "marked a.mcap bad: slid off the edge",
        "marked b.mcap bad: slid off the edge",
    ]
    for path in trials:
        with TrialReader(path) as reader:
            assert reader.review is not None
            assert (reader.review.verdict, reader.review.note) == ("bad", "slid off the edge")
    good = slipkit("mark", str(b), "--good")
    assert good.code == 0 and good.out.splitlines() == ["marked b.mcap good"], good
    info = slipkit("info", str(a))
    assert info.code == 0, info
    (line,) = [x for x in info.out.splitlines() if x.startswith("review:")]
    assert line.startswith("review: bad: slid off the edge (marked by ")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["{a}"], "error: give one of --bad or --good"),
        (["{a}", "--bad", "--good"], "error: --bad and --good exclude each other"),
        (["{a}", "{dir}/missing.mcap", "--bad"], "error: {dir}/missing.mcap: no such trial file"),
        (
            ["{dir}/c.mcap.partial", "--bad"],
            "error: {dir}/c.mcap.partial is an unfinished recording; recover it first",
        ),
        (
            ["{a}", "s3://bucket/t.mcap", "--bad"],
            "error: s3://bucket/t.mcap: only local trial files can be marked",
        ),
        (["{dir}/junk.mcap", "--bad"], "not an MCAP file"),
    ],
    ids=["no-flag", "both-flags", "missing", "partial", "url", "unreadable"],
)
def test_what_mark_refuses_is_one_error_line_and_nothing_changes(
    trials: list[Path], args: list[str], message: str
) -> None:
    a = trials[0]
    folder = a.parent
    (folder / "c.mcap.partial").write_bytes(a.read_bytes()[:4000])
    (folder / "junk.mcap").write_bytes(b"junk")
    before = hashlib.sha256(a.read_bytes()).hexdigest()
    result = slipkit("mark", *(x.format(a=a, dir=folder) for x in args))
    assert_clean_error(result, message.format(dir=folder))
    assert hashlib.sha256(a.read_bytes()).hexdigest() == before  # checked before any is rewritten
    with TrialReader(a) as reader:
        assert reader.review is None
