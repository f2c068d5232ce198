"""The one way tests run the `slipkit` command line.

* `slipkit(*args)`: a subprocess, as a user runs it (the console script's own error handling,
  exit status, signals and start-up included); a hang is a failed `Result`, not a stuck suite.
* `slipkit_popen(*args)`: the same process left running, for tests that signal or kill it.
* `invoke(*args)`: typer's in-process runner on `slipkit.cli.app`, for tests of a command's own
  logic (the exception it raises, not how the console script prints it); no start-up cost.
"""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from typer.testing import CliRunner
from typer.testing import Result as InvokeResult

ROOT = Path(__file__).resolve().parents[1]
COMMAND = (sys.executable, "-m", "slipkit")


@dataclass(frozen=True)
class Result:
    """One finished `slipkit` process (`code` -1: it did not finish within its timeout)."""

    args: tuple[str, ...]
    code: int
    out: str
    err: str
    elapsed_s: float = 0.0

    def __str__(self) -> str:
        return (
            f"slipkit {' '.join(self.args)}\n  exit {self.code} after {self.elapsed_s:.1f} s\n"
            f"  stdout: {self.out[-800:]!r}\n  stderr: {self.err[-1500:]!r}"
        )


def slipkit(
    *args: str, timeout: float = 120.0, cwd: Path | None = None, prefix: tuple[str, ...] = ()
) -> Result:
    """Run `python -m slipkit ARGS` in `cwd` (the repository by default) and wait for it.

    `prefix` goes before the command (`("sh", "-c", 'ulimit -v N && exec "$0" "$@"')`)."""
    started = time.monotonic()
    try:
        proc = subprocess.run(
            [*prefix, *COMMAND, *args],
            capture_output=True,
            text=True,
            timeout=timeout,
            cwd=cwd or ROOT,
            stdin=subprocess.DEVNULL,
            check=False,
        )
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode(errors="replace") if isinstance(exc.stdout, bytes) else exc.stdout or ""
        return Result(tuple(args), -1, out, f"TIMEOUT after {timeout:g} s", time.monotonic() - started)
    return Result(tuple(args), proc.returncode, proc.stdout, proc.stderr, time.monotonic() - started)


def slipkit_popen(*args: str, cwd: Path | None = None, **popen: Any) -> subprocess.Popen[Any]:
    """Start `python -m slipkit ARGS` and return at once (stdout and stderr piped as text unless
    `popen` says otherwise); the caller waits for, signals or kills it."""
    options: dict[str, Any] = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True}
    options.update(popen)
    return subprocess.Popen([*COMMAND, *args], cwd=cwd or ROOT, **options)


def invoke(*args: str) -> InvokeResult:
    """`slipkit ARGS` in this process: the exception a command raises is `result.exception`."""
    from slipkit.cli import _register_commands, app

    _register_commands()
    return CliRunner().invoke(app, list(args))


def assert_clean_error(result: Result, match: str) -> str:
    """A one-line `error: …` on stderr (and nothing else there), a non-zero exit, no traceback;
    returns that line."""
    assert result.code != 0, result
    assert "Traceback" not in result.err + result.out, result
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result
    assert match in lines[0], lines[0]
    return lines[0]


def assert_error_line(result: Result, match: str) -> str:
    """Like `assert_clean_error`, for commands that print progress first: a non-zero exit, no
    traceback, exactly one `error: …` line on stderr, holding `match`; returns it."""
    assert result.code != 0, result
    assert "Traceback" not in result.err + result.out, result
    errors = [line for line in result.err.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and match in errors[0], result.err
    return errors[0]
