"""Run the `slipkit` command line as a user would: a subprocess, its output and exit status."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Result:
    code: int
    out: str
    err: str


def run_cli(*args: str, timeout: float = 120.0, cwd: Path | None = None) -> Result:
    proc = subprocess.run(
        [sys.executable, "-m", "slipkit", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd or ROOT,
        check=False,
    )
    return Result(proc.returncode, proc.stdout, proc.stderr)


def assert_clean_error(result: Result, match: str) -> None:
    """A one-line `error: …` on stderr, a non-zero exit, no traceback."""
    assert result.code != 0, result
    assert "Traceback" not in result.err + result.out, result.err
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.err
    assert match in lines[0], lines[0]


@pytest.fixture
def cli() -> type:
    return type("CLI", (), {"run": staticmethod(run_cli)})
