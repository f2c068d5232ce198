"""The CLI loads only what the command it runs needs: each command module registers the commands
`slipkit.cli.COMMAND_MODULES` says, and a command's start-up leaves other commands' heavy libraries
(Rerun, polars, scipy) unimported."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import typer

from slipkit.cli import COMMAND_MODULES, _command_module
from tests.cli import ROOT

DEMO_PLAN = ROOT / "maneuvers" / "example_plans" / "demo_campaign.toml"  # no import: start-up is measured
HEAVY = ("rerun", "polars", "scipy")
#: `python -m slipkit ARGS` that prints, at exit, which of HEAVY it had imported.
PROBE = (
    "import atexit, runpy, sys; "
    f"atexit.register(lambda: print('LOADED', [m for m in {HEAVY!r} if m in sys.modules], file=sys.stderr)); "
    "sys.argv = ['slipkit', *sys.argv[1:]]; runpy.run_module('slipkit', run_name='__main__')"
)


@pytest.mark.parametrize("module", list(COMMAND_MODULES))
def test_each_module_registers_the_commands_the_cli_expects(module: str) -> None:
    app = typer.Typer()
    importlib.import_module(f"slipkit.commands.{module}").register(app)
    names = tuple(c.name for c in app.registered_commands)
    assert names == COMMAND_MODULES[module]


def test_the_command_named_picks_its_module() -> None:
    assert _command_module(["info", "t.mcap"]) == "info"
    assert _command_module(["-v", "export-bag", "t.mcap", "-o", "x"]) == "bag"
    assert _command_module(["--verbose", "import", "--help"]) == "bag"
    assert _command_module(["export", "--help"]) == "export"
    for every in ([], ["--help"], ["-v"], ["--version"], ["exprot", "t.mcap"], ["t.mcap", "info"]):
        assert _command_module(every) is None, every


def probe(*args: str) -> tuple[subprocess.CompletedProcess[str], list[str]]:
    command = [sys.executable, "-c", PROBE, *args]
    proc = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=120, check=False)
    line = next(x for x in proc.stderr.splitlines() if x.startswith("LOADED "))
    loaded: list[str] = ast.literal_eval(line.removeprefix("LOADED "))
    return proc, loaded


def test_commands_load_only_their_own_libraries(tmp_path: Path) -> None:
    missing = tmp_path / "missing"
    a_file = tmp_path / "afile"  # `record` creates a missing OUT_DIR: a file in the way fails fast
    a_file.write_text("")
    cases: list[tuple[list[str], int, tuple[str, ...]]] = [  # args, exit status, may load
        (
            [
                "run",
                str(DEMO_PLAN),
                "--dry-run",
                "--out",
                str(missing),
            ],
            0,
            (),
        ),
        (["record", str(a_file), "--sim"], 2, ()),
        (["sim", "--host", "8.8.8.8"], 1, ()),
        (["recover", str(tmp_path / "t.mcap.partial")], 1, ()),
        (["view", "--help"], 0, ()),
        (["info", str(tmp_path / "t.mcap")], 1, ("polars",)),
        (["label", str(missing)], 1, ("polars", "scipy")),
        (["train", str(missing), "-o", str(tmp_path / "m.npz")], 1, ("scipy",)),
        (["--help"], 0, ("polars", "scipy")),  # `export` needs labeller's Balance for its options
    ]
    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(lambda c: probe(*c[0]), cases))
    for (args, code, allowed), (proc, loaded) in zip(cases, results, strict=True):
        assert proc.returncode == code, (args, proc.stderr)
        assert "Traceback" not in proc.stderr, proc.stderr
        assert set(loaded) <= set(allowed), f"slipkit {' '.join(args)} imported {loaded}"
    help_text = results[-1][0].stdout
    for names in COMMAND_MODULES.values():
        for name in names:
            assert f" {name} " in help_text, f"`slipkit --help` does not list {name}:\n{help_text}"
