"""Every `slipkit` command the README prints runs as printed in an empty folder set up by `slipkit init`.

The commands run through a shell in the README's order, so each finds what the ones before it
made (globs included). There is no robot, no display and no object store here: the commands that
need one must end with one clean `error:` line (or succeed), never a traceback; every other
command must succeed.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.cli import ROOT

README = ROOT / "README.md"
#: Where no RTDE controller listens: the filled-in rig file's robot, so a robot command fails fast.
NO_ROBOT_URL = "ur://127.0.0.254"


def readme_commands() -> list[str]:
    """The `slipkit …` lines of the README's shell blocks (not the --help reference, not TOML/Python)."""
    commands: list[str] = []
    for block in re.findall(r"^```([a-z]*)\n(.*?)^```", README.read_text(encoding="utf-8"), re.M | re.S):
        language, body = block
        if language in ("toml", "python"):
            continue
        commands += [line for line in body.splitlines() if line.startswith("slipkit ")]
    return commands


def needs_the_bench(command: str) -> bool:
    """A robot (a plan or rig file's arm), a display, a terminal (the console) or an object
    store (an s3:// URL)."""
    words = command.split("#", 1)[0].split()
    if "--spawn" in words or any(w.startswith("s3://") for w in words) or words[1] == "console":
        return True
    if "--sim" in words or "--dry-run" in words:
        return False
    return words[1] in ("record", "run")


def test_the_readme_lists_the_commands_this_test_runs() -> None:
    commands = readme_commands()
    assert commands[0] == "slipkit init" or commands[0].startswith("slipkit init ")
    assert any("--sim" in c for c in commands) and any(needs_the_bench(c) for c in commands)


@pytest.mark.slow
def test_every_readme_command_runs_as_printed_in_an_empty_folder(tmp_path: Path) -> None:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    failures: list[str] = []
    for command in readme_commands():
        proc = subprocess.run(
            ["bash", "-c", command],
            cwd=tmp_path,
            env=env,
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
        )
        errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
        if command.startswith("slipkit init"):  # the user fills in the rig file: here, no robot
            rig = tmp_path / "rig.toml"
            rig.write_text(re.sub(r'"ur://[^"]+"', f'"{NO_ROBOT_URL}"', rig.read_text(encoding="utf-8")))
        if "Traceback" in proc.stderr or proc.returncode == 70:
            failures.append(f"{command}: a bug\n{proc.stderr}")
        elif needs_the_bench(command):
            if proc.returncode != 0 and len(errors) != 1:
                failures.append(f"{command}: exit {proc.returncode} without one error line\n{proc.stderr}")
        elif proc.returncode != 0:
            failures.append(f"{command}: exit {proc.returncode}\n{proc.stderr}")
    assert failures == [], "\n\n".join(failures)
    for made in (
        "trials/plastic-01.mcap",
        "trials/plastic-01.rrd",
        "dataset/card.json",
        "dataset-holdout/card.json",
        "catalog.parquet",
        "dataset-sphere/card.json",
        "dataset-cluster/card.json",
    ):
        assert (tmp_path / made).exists(), made
