"""A real terminal for tests of terminal programs: a tmux server of the test's own (its socket
under the test's tmp dir), one window of a fixed size, `send` to type and `screen` to read it."""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

from tests.cli import COMMAND, ROOT


class Tmux:
    """One tmux session running one command (see the module docstring)."""

    def __init__(self, tmp_path: Path, *, width: int, height: int) -> None:
        if shutil.which("tmux") is None:  # the machine image ships it (docs: testing as a person would)
            pytest.fail("tmux is not installed: the console's terminal tests need it")
        self.socket = str(tmp_path / "tmux.sock")
        self.width, self.height = width, height
        self.target = "console"

    def _tmux(self, *args: str, check: bool = True) -> str:
        result = subprocess.run(
            ["tmux", "-S", self.socket, *args], capture_output=True, text=True, check=False, timeout=20
        )
        if check and result.returncode != 0:
            raise AssertionError(f"tmux {' '.join(args)}: {result.stderr.strip()}")
        return result.stdout

    def start(self, args: Sequence[str], *, log: Path) -> None:
        """`slipkit ARGS` in a window of the terminal's size (the screen is its stderr, as Textual
        draws there); `EXITED <status>` is appended to `log` when it ends."""
        env = {k: v for k, v in os.environ.items() if not k.startswith("TMUX")}
        env["PYTHONPATH"] = str(ROOT)
        command = " ".join(shlex.quote(a) for a in (*COMMAND, *args))
        command += f"; echo EXITED $? >> {shlex.quote(str(log))}; sleep 600"
        subprocess.run(
            ["tmux", "-S", self.socket, "-f", "/dev/null", "new-session", "-d", "-s", self.target,
             "-x", str(self.width), "-y", str(self.height), "-c", str(ROOT), command],
            check=True, env=env, timeout=20,
        )  # fmt: skip
        self._tmux("set-option", "-g", "status", "off")
        self._tmux("resize-window", "-t", self.target, "-x", str(self.width), "-y", str(self.height))

    def send(self, *keys: str) -> None:
        """Keys as tmux names them (PageDown, Escape, Enter, or text with -l)."""
        self._tmux("send-keys", "-t", self.target, *keys)

    def type(self, text: str) -> None:
        self._tmux("send-keys", "-t", self.target, "-l", text)

    def screen(self) -> str:
        return self._tmux("capture-pane", "-p", "-t", self.target)

    def wait_for(
        self, found: Callable[[str], bool], timeout_s: float, what: str, *, poll_s: float = 0.1
    ) -> str:
        """The screen once `found(screen)` holds (AssertionError with the screen after the timeout);
        read every `poll_s` (each read costs the tmux server a redraw)."""
        deadline = time.monotonic() + timeout_s
        screen = self.screen()
        while not found(screen):
            if time.monotonic() > deadline:
                raise AssertionError(f"no {what} within {timeout_s} s; the screen:\n{screen}")
            time.sleep(poll_s)
            screen = self.screen()
        return screen

    def pid(self) -> int:
        """The process running in the window (the console)."""
        out = self._tmux("list-panes", "-t", self.target, "-F", "#{pane_pid}")
        shell = int(out.split()[0])
        children = subprocess.run(["pgrep", "-P", str(shell)], capture_output=True, text=True, check=False)
        pids = [int(p) for p in children.stdout.split()]
        return pids[0] if pids else shell

    def kill_window(self) -> None:
        """Close the terminal (the programs in it get SIGHUP)."""
        self._tmux("kill-window", "-t", self.target, check=False)

    def close(self) -> None:
        self._tmux("kill-server", check=False)
