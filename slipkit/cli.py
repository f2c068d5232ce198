"""The `slipkit` console script: assembles each package's commands and owns the terminal.

Every error of one of our packages (their error bases, listed in `_known_errors`) becomes one line
`error: …` on stderr and a non-zero exit. Anything else is a bug: it says so in one line, exit code
70, and `-v` prints its traceback.
"""

from __future__ import annotations

import errno
import importlib
import logging
import sys
import traceback
from collections.abc import Sequence
from typing import Annotated

import typer
from rich.console import Console

from schemas.errors import TrialError
from slipkit.errors import CliError
from slipkit.interrupts import INTERRUPTS, Interrupted

#: Command modules under slipkit.commands and the commands each adds, in `--help` order. Each
#: module imports its libraries (Rerun, polars, scipy …) itself, so a command loads only its own.
COMMAND_MODULES: dict[str, tuple[str, ...]] = {
    "init": ("init",),
    "info": ("info",),
    "recover": ("recover",),
    "sim": ("sim",),
    "record": ("record",),
    "run": ("run",),
    "run_one": ("run-one",),
    "teach": ("teach",),
    "mark": ("mark",),
    "console": ("console",),
    "replay": ("replay",),
    "label": ("label",),
    "export": ("export",),
    "catalog": ("catalog",),
    "evaluate": ("evaluate",),
    "view": ("view",),
    "train": ("train",),
    "bag": ("import", "export-bag"),
}
#: The options of `slipkit` itself (none takes a value): skipped to find the command's name.
ROOT_OPTIONS = frozenset({"--version", "--verbose", "-v", "--help"})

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
        from slipkit.version import __version__  # importlib.metadata: only when asked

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
        # fsspec's async stores (s3fs on aiohttp) leave a request's write task behind when the
        # connection is reset, and asyncio logs it at exit as "Task exception was never retrieved"
        # with a traceback; the failure itself is the command's `error: …` line. -v shows it.
        logging.getLogger("asyncio").setLevel(logging.CRITICAL)


#: A trial file that cannot be written: the disk is full, the file-size limit, the quota.
WRITE_FAILURE_ERRNOS = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT})


def _hide_write_failures(record: logging.LogRecord) -> bool:
    """Leave out the library log lines about a trial file that could not be written (the writer's
    flush timer and its close both log it): the command ends with that failure as its one
    `error: …` line, which names the file and how to recover it. `-v` shows them."""
    args = record.args if isinstance(record.args, tuple) else ()
    found = [*args, record.exc_info[1] if record.exc_info else None]
    return not any(isinstance(a, OSError) and a.errno in WRITE_FAILURE_ERRNOS for a in found)


_registered: set[str] = set()


def _command_module(argv: Sequence[str]) -> str | None:
    """The module of the command `argv` (the arguments after `slipkit`) runs; None when it names
    no known command (`--help`, no arguments, a mistyped name: every command is needed then)."""
    for arg in argv:
        if arg in ROOT_OPTIONS:
            continue
        return next((module for module, names in COMMAND_MODULES.items() if arg in names), None)
    return None


def _register_commands(argv: Sequence[str] | None = None) -> None:
    """Add the commands to `app`: every one, or with `argv` only the module of the command it runs
    (start-up then imports that command's libraries alone). Registering a module twice is a no-op."""
    only = _command_module(argv) if argv is not None else None
    for name in COMMAND_MODULES:
        if (only is not None and name != only) or name in _registered:
            continue
        module = importlib.import_module(f"slipkit.commands.{name}")
        module.register(app)
        _registered.add(name)


def _known_errors() -> tuple[type[BaseException], ...]:
    """The error bases of every package: a user sees their message, never a traceback.

    Only the packages already imported count: an error of a package that was never imported
    cannot have been raised (and importing them here would cost `slipkit` a second of start-up).
    """
    bases: list[type[BaseException]] = [TrialError, CliError]
    for module_name, attr in (
        ("recorder.errors", "RecorderError"),
        ("maneuvers.errors", "ManeuverError"),
        ("labeller.errors", "LabellerError"),
        ("viewer.errors", "ViewerError"),
        ("detectors.errors", "DetectorError"),
        ("sim.errors", "SimError"),
    ):
        base = getattr(sys.modules.get(module_name), attr, None)
        if isinstance(base, type) and issubclass(base, BaseException):
            bases.append(base)
    return tuple(bases)


#: sysexits.h EX_SOFTWARE: an internal error, told apart from a user's error (1, 2).
BUG_EXIT_CODE = 70


def _report_bug(exc: BaseException) -> None:
    """An exception no package turned into its own error: a bug in slipkit, never hidden."""
    if logging.getLogger().isEnabledFor(logging.DEBUG):
        traceback.print_exception(exc, file=sys.stderr)
    where = "" if logging.getLogger().isEnabledFor(logging.DEBUG) else " (-v shows the traceback)"
    stderr.print(f"error: internal error, a bug in slipkit{where}: {type(exc).__name__}: {exc}", markup=False)
    sys.exit(BUG_EXIT_CODE)


def main() -> None:
    """Console-script entry point."""
    # First of all: SIGTERM and SIGHUP act as Ctrl-C, and none of them prints a traceback, not
    # even while the command's libraries are still being imported (up to ~1 s).
    INTERRUPTS.install()
    try:
        _register_commands(sys.argv[1:])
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
        _report_bug(exc)
    sys.exit(code if isinstance(code, int) else 0)
