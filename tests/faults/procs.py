"""Helpers of the fault-injection suite: the CLI as a subprocess, clean-error checks, rig processes."""

from __future__ import annotations

import hashlib
import os
import signal
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from tests.cli import ROOT, Result, slipkit

__all__ = ["ROOT", "Result", "slipkit"]  # the faults' modules import the runner from here too

#: Concurrent CLI processes: each spends 0.4-1.4 s of CPU importing, some wait on rigs or timeouts.
WORKERS = 4
#: How often a poll loop looks through /proc for rigs (a scan costs ~2 ms of CPU; a rig lives for
#: seconds, and whoever checks that the rigs are gone scans once more at the end).
RIG_SCAN_S = 0.25


def slipkit_many(
    commands: Sequence[Sequence[str]], *, timeout: float | Sequence[float] = 60.0
) -> list[Result]:
    """Several independent `slipkit` processes, run side by side (started in order); results in order.
    `timeout` is one for all or one per command."""
    timeouts = [timeout] * len(commands) if isinstance(timeout, int | float) else list(timeout)
    with ThreadPoolExecutor(max_workers=WORKERS) as pool:
        jobs = zip(commands, timeouts, strict=True)
        return list(pool.map(lambda job: slipkit(*job[0], timeout=job[1]), jobs))


def error_problem(result: Result, *, usage_ok: bool = True) -> str | None:
    """Why `result` is not a clean failure, or None when it is.

    Clean: non-zero exit, no traceback, exactly one `error: …` line on stderr and nothing after it
    (status lines before it, such as progress or `skipped: …`, are allowed). Pure argument-parsing
    errors may instead be click's `Usage: … Error: …` block with exit 2 (when `usage_ok`).
    """
    if result.code == -1:
        return "did not finish (hung)"
    if result.code == 0:
        return "exit status 0 for a bad input"
    if "Traceback" in result.err + result.out:
        return "printed a traceback"
    lines = [line for line in result.err.splitlines() if line.strip()]
    if usage_ok and result.code == 2 and any(line.startswith("Usage: ") for line in lines):
        return None if any(line.startswith("Error: ") for line in lines) else "usage block without Error:"
    errors = [i for i, line in enumerate(lines) if line.startswith("error: ")]
    if len(errors) != 1:
        return f"{len(errors)} `error: ` lines on stderr (want 1)"
    if errors[0] != len(lines) - 1:
        return "stderr goes on after the `error: ` line (a multi-line error)"
    return None


def assert_clean_error(result: Result, match: str = "", *, usage_ok: bool = True) -> None:
    """`result` failed cleanly (see `error_problem`), its error line containing `match`."""
    problem = error_problem(result, usage_ok=usage_ok)
    assert problem is None, f"{problem}:\n{result}"
    assert match in result.err, f"{match!r} not in the error:\n{result}"


def digests(paths: Iterable[Path]) -> dict[Path, str]:
    """SHA-256 of every file under `paths` (files, or directories walked)."""
    found: dict[Path, str] = {}
    for path in paths:
        files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
        for file in files:
            found[file] = hashlib.sha256(file.read_bytes()).hexdigest()
    return found


# -- processes ----------------------------------------------------------------------------------


def _cmdline(pid: int) -> list[str]:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
    except OSError:
        return []


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return "X"


def rigs_of(parent_pid: int) -> set[int]:
    """Live simulated-rig processes started by `parent_pid` (the rig is told `--parent-pid`, so
    it is found even after its parent died and it was re-parented)."""
    found: set[int] = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        cmd = _cmdline(int(entry.name))
        if "sim.rig" in cmd and "--parent-pid" in cmd:
            given = cmd[cmd.index("--parent-pid") + 1] if cmd.index("--parent-pid") + 1 < len(cmd) else ""
            if given == str(parent_pid) and _state(int(entry.name)) not in ("Z", "X"):
                found.add(int(entry.name))
    return found


def rig_host(pid: int) -> str | None:
    """The loopback address a rig process serves (its `--host`)."""
    cmd = _cmdline(pid)
    return cmd[cmd.index("--host") + 1] if "--host" in cmd else None


def wait_gone(pids: Iterable[int], timeout_s: float = 10.0) -> set[int]:
    """Wait for processes to exit; the ones still alive after `timeout_s`."""
    pending = set(pids)
    deadline = time.monotonic() + timeout_s
    while pending and time.monotonic() < deadline:
        pending = {pid for pid in pending if _state(pid) not in ("Z", "X")}
        if pending:
            time.sleep(0.05)
    return pending


def kill_rigs(pids: Iterable[int]) -> None:
    """Last-resort cleanup of rigs a test started (each in its own process group)."""
    for pid in pids:
        try:
            os.killpg(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            continue
