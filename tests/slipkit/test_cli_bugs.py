"""Only the packages' own errors become `error: …` lines; anything else is reported as a bug."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# A command that fails with an exception no package raises on purpose.
SCRIPT = textwrap.dedent(
    """
    import sys
    from slipkit import cli

    @cli.app.command("boom")
    def boom() -> None:
        raise {exc}

    sys.argv = ["slipkit", *sys.argv[1:]]
    cli.main()
    """
)


def _run(exc: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", SCRIPT.format(exc=exc), *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
        check=False,
    )


@pytest.mark.parametrize("exc", ["ValueError('bad maths')", "OSError(5, 'I/O error')", "KeyError('x')"])
def test_a_foreign_exception_is_a_bug_report(exc: str) -> None:
    proc = _run(exc, "boom")
    assert proc.returncode == 70, proc.stderr
    assert "Traceback" not in proc.stderr
    (line,) = proc.stderr.splitlines()
    assert line.startswith("error: internal error, a bug in slipkit (-v shows the traceback): ")
    assert exc.split("(", maxsplit=1)[0] in line


def test_verbose_prints_the_traceback() -> None:
    proc = _run("ValueError('bad maths')", "-v", "boom")
    assert proc.returncode == 70
    assert "Traceback (most recent call last)" in proc.stderr and ", in boom" in proc.stderr
    assert proc.stderr.rstrip().splitlines()[-1] == (
        "error: internal error, a bug in slipkit: ValueError: bad maths"
    )


def test_a_package_error_stays_one_plain_line() -> None:
    proc = _run("__import__('labeller.errors').errors.LabelConfigError('--window must be > 0')", "boom")
    assert proc.returncode == 1
    assert proc.stderr.splitlines() == ["error: --window must be > 0"]
