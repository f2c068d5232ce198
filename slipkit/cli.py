"""The `slipkit` console script: assembles each package's commands and owns the terminal.

Every known failure becomes one line `error: …` on stderr and a non-zero exit; a traceback is a bug.
"""

from __future__ import annotations

import errno
import importlib
import logging
import sys
from typing import Annotated

import typer
from rich.console import Console

from schemas.errors import TrialError
from slipkit.errors import CliError
from slipkit.interrupts import INTERRUPTS, Interrupted
from slipkit.version import __version__

#: Command modules under slipkit.commands, registered in this order in `--help`.
COMMAND_MODULES = ("info", "recover", "sim", "record", "run", "label", "export", "view", "bag")

app = typer.Typer(
    name="slipkit",
    help="Record, label and export tactile slip data (TakkTile fingertip on a UR10).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)
stderr = Console(stderr=True, highlight=False, soft_wrap=True)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"slipkit {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = False,
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Log debug messages to stderr.")] = False,
) -> None:
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not verbose:
        for handler in logging.getLogger().handlers:
            handler.addFilter(_hide_write_failures)


#: A trial file that cannot be written: the disk is full, the file-size limit, the quota.
WRITE_FAILURE_ERRNOS = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT})


def _hide_write_failures(record: logging.LogRecord) -> bool:
    """Leave out the library log lines about a trial file that could not be written (the writer's
    flush timer and its close both log it): the command ends with that failure as its one
    `error: …` line, which names the file and how to recover it. `-v` shows them."""
    args = record.args if isinstance(record.args, tuple) else ()
    found = [*args, record.exc_info[1] if record.exc_info else None]
    return not any(isinstance(a, OSError) and a.errno in WRITE_FAILURE_ERRNOS for a in found)


def _register_commands() -> None:
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"slipkit.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"slipkit.commands.{name}":
                continue  # command not built yet
            raise
        module.register(app)


def _known_errors() -> tuple[type[BaseException], ...]:
    """The error bases of every package: a user sees their message, never a traceback."""
    bases: list[type[BaseException]] = [TrialError, CliError, OSError, ValueError]
    for module_name, attr in (
        ("recorder.errors", "RecorderError"),
        ("maneuvers.errors", "ManeuverError"),
        ("labeller.errors", "LabellerError"),
        ("viewer.errors", "ViewerError"),
        ("sim.errors", "SimError"),
    ):
        try:
            bases.append(getattr(importlib.import_module(module_name), attr))
        except (ModuleNotFoundError, AttributeError):
            continue
    return tuple(bases)


def main() -> None:
    """Console-script entry point."""
    # First of all: SIGTERM and SIGHUP act as Ctrl-C, and none of them prints a traceback, not
    # even while the commands are still being imported (~1.5 s).
    INTERRUPTS.install()
    try:
        _register_commands()
        code = app(standalone_mode=False)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        stderr.print("error: aborted")
        sys.exit(130)
    except Interrupted as exc:
        stderr.print(f"error: {exc.message}", markup=False)
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        stderr.print("error: interrupted")
        sys.exit(130)
    except Exception as exc:
        if isinstance(exc, typer.TyperException) and hasattr(exc, "show"):
            exc.show()  # usage errors from argument parsing
            sys.exit(getattr(exc, "exit_code", 2))
        if isinstance(exc, _known_errors()):
            code = getattr(exc, "exit_code", 1)
            stderr.print(f"error: {exc}", markup=False)
            sys.exit(code if isinstance(code, int) and code > 0 else 1)
        raise
    sys.exit(code if isinstance(code, int) else 0)
