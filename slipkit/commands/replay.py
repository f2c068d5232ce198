"""`slipkit replay`: play recorded trials back through the recorder's sync loop, as a live rig would."""

from __future__ import annotations

import contextlib
import math
import signal
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.live import Live
from rich.text import Text

from slipkit.detection import MODEL_HELP, detector_summary, live_detector
from slipkit.errors import CliError
from slipkit.interrupts import INTERRUPTS, Interrupted
from slipkit.outdir import output_directory
from slipkit.trialfiles import local_files

if TYPE_CHECKING:
    from detectors.live import LiveDetector
    from recorder.replay import ReplayProgress, ReplayStats

REPLAY_DETECTOR_HELP = (
    "Run a slip detector live on the replayed stream (psd, tcn, or module:attribute), in its own "
    "process; --view shows its answers beside the true label, -o writes them on /detector/output."
)

PANEL_PERIOD_S = 0.25


def parse_rate(text: str) -> float | None:
    """`--rate`: a multiple of real time (1, 2, 0.5, ...) or `max` (None: as fast as possible)."""
    if text.strip().lower() == "max":
        return None
    try:
        rate = float(text)
    except ValueError:
        rate = math.nan
    if not (math.isfinite(rate) and rate > 0):
        raise CliError(f"--rate must be a number > 0 (1 is real time) or max, got {text!r}")
    return rate


def consumers_for(*, view: bool, trials: list[Path], detector: bool = False) -> list[object]:
    """What the replayed stream goes to (each an `on_sync_batch` consumer; `recorder.replayfeed`);
    `detector`: a live detector runs, and the view shows its lane."""
    consumers: list[object] = []
    if view:
        from slipkit.replayview import ReplayView

        consumers.append(ReplayView.for_trials(trials, detector=detector))
    return consumers


def render_progress(p: ReplayProgress, rate: float | None) -> Text:
    """One status line: trial k/n, recorded time played, pace."""
    pace = p.virtual_s / p.wall_s if p.wall_s > 0 else 0.0
    return Text.assemble(
        ("▶ ", "green"),
        (f"trial {p.trial + 1}/{p.trials} ", "bold"),
        (f"{p.path.name}  ", ""),
        (f"{p.virtual_s:8.1f} s played  {p.samples} samples  pace {pace:6.2f}x", ""),
        (f"   (rate {'max' if rate is None else f'{rate:g}'}; Ctrl-C stops)", "dim"),
    )


def summary_lines(stats: ReplayStats) -> list[str]:
    """The summary printed at the end."""
    trials = len(stats.trials)
    lines = [
        f"replayed {trials} trial{'s' if trials != 1 else ''}"
        + (" (stopped early)" if stats.stopped else "")
        + f": {stats.samples} samples, {stats.virtual_s:.2f} s of recording in {stats.wall_s:.2f} s"
        + f" (pace {stats.pace:.2f}x)"
    ]
    if stats.tick_error_p99_ms is not None and stats.tick_error_p50_ms is not None:
        lines.append(
            f"  tick interval error p50 {stats.tick_error_p50_ms:.3f} ms, "
            f"p99 {stats.tick_error_p99_ms:.3f} ms, late ticks {stats.late_ticks}"
        )
    lines.extend(
        f"  {c.name}: {c.errors} call(s) raised, {c.dropped_samples} sample(s) not delivered"
        + (", stalled" if c.stalled else "")
        for c in stats.consumers
        if c.errors or c.dropped_samples or c.stalled
    )
    lines.extend(f"  wrote {t.written}" for t in stats.trials if t.written is not None)
    return lines


class _Replay:
    """The replay on a worker thread, so the terminal stays live and Ctrl-C can stop it."""

    def __init__(
        self,
        trials: list[Path],
        *,
        rate: float | None,
        out_dir: Path | None,
        view: bool,
        detector: LiveDetector | None = None,
    ) -> None:
        self.trials, self.rate, self.out_dir, self.view = trials, rate, out_dir, view
        self.detector = detector
        self.stop = threading.Event()
        self.latest: ReplayProgress | None = None
        self.stats: ReplayStats | None = None
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="replay", daemon=True)

    def _run(self) -> None:
        from recorder.replay import replay_trials

        try:
            consumers = consumers_for(view=self.view, trials=self.trials, detector=self.detector is not None)
            try:
                self.stats = replay_trials(
                    self.trials,
                    rate=self.rate,
                    consumers=consumers,
                    out_dir=self.out_dir,
                    progress=self._progress,
                    stop=self.stop,
                    detector=self.detector,
                )
            finally:
                for consumer in consumers:
                    close = getattr(consumer, "close", None)
                    if callable(close):
                        close()
        except BaseException as exc:  # re-raised on the main thread
            self.error = exc

    def _progress(self, progress: ReplayProgress) -> None:
        self.latest = progress  # one assignment: the loop's thread never waits for the terminal

    def run(self) -> ReplayStats:
        console = Console(stderr=True)
        live = Live(console=console, transient=True, auto_refresh=False) if console.is_terminal else None
        self._thread.start()
        with live or contextlib.nullcontext():
            while self._thread.is_alive():
                self._thread.join(PANEL_PERIOD_S)
                if live is not None and self.latest is not None:
                    live.update(render_progress(self.latest, self.rate), refresh=True)
        if self.error is not None:
            raise self.error
        assert self.stats is not None
        return self.stats


def register(app: typer.Typer) -> None:
    @app.command("replay")
    def replay_command(  # noqa: PLR0917  # one parameter per command-line option
        names: Annotated[
            list[str],
            typer.Argument(
                metavar="TRIAL", help="Finished trial files (.mcap), played in order; paths or fsspec URLs."
            ),
        ],
        rate: Annotated[
            str,
            typer.Option(
                "--rate", help="Pace: a multiple of real time (1 = as recorded, 2 = twice as fast) or max."
            ),
        ] = "1",
        out_dir: Annotated[
            Path | None,
            typer.Option(
                "--out", "-o", help="Also write each re-synchronised trial to DIR/NAME.mcap (default: none)."
            ),
        ] = None,
        view: Annotated[
            bool,
            typer.Option(
                "--view", help="Show the replayed stream live in a Rerun viewer (spawned if none runs)."
            ),
        ] = False,
        detector: Annotated[
            str | None, typer.Option("--detector", metavar="SPEC", help=REPLAY_DETECTOR_HELP)
        ] = None,
        model: Annotated[Path | None, typer.Option("--model", metavar="FILE", help=MODEL_HELP)] = None,
    ) -> None:
        """Play trials back through the recorder's own handlers and 100 Hz sync loop, as a live rig.

        The raw streams (/takktile/raw with the trial's calibration, /robot/state, /ft/wrench) are delivered
        as they were received, at --rate times real pace (or as fast as possible with --rate
        max), and synchronised again; the result goes to the consumers (--view) and, with -o, to
        a new trial file. Nothing is written otherwise. Ctrl-C stops after the current tick.
        Prints the samples, the pace and, at a paced rate, the p99 tick interval error.
        """
        pace = parse_rate(rate)
        if out_dir is not None:
            output_directory(out_dir, "--out")
        trials = local_files(names)
        with contextlib.ExitStack() as stack:
            live = stack.enter_context(live_detector(detector, model))  # its process: the main thread's
            stats = _run(_Replay(trials, rate=pace, out_dir=out_dir, view=view, detector=live))
        for line in [*summary_lines(stats), *detector_summary(live)]:
            typer.echo(line)


def _run(replay: _Replay) -> ReplayStats:
    """The replay, with Ctrl-C stopping it after the current tick (twice: at once)."""

    def first(_: Interrupted) -> None:
        replay.stop.set()

    def second() -> None:
        raise Interrupted(INTERRUPTS.signum or signal.SIGINT)

    with INTERRUPTS.taken_over(first=first, second=second):
        return replay.run()
