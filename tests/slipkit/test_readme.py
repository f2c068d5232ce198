"""The README's command reference is generated from `--help`; this keeps the two in sync."""

from __future__ import annotations

from pathlib import Path

from slipkit.clidoc import END, START, reference

README = Path(__file__).resolve().parents[2] / "README.md"


def test_cli_reference_matches_help() -> None:
    text = README.read_text(encoding="utf-8")
    block = text.split(START, 1)[1].split(END, 1)[0].strip("\n")
    assert block == reference(), "README is stale: run `python -m slipkit.clidoc --write README.md`"


def test_quick_start_is_the_two_commands() -> None:
    text = README.read_text(encoding="utf-8")
    quick = text.split("## Quick start", 1)[1].split("```", 2)[1]
    assert quick.strip().splitlines() == ["make demo", "make test"]
