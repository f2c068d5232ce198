"""`slipkit evaluate DATASET|TRIALS... --detector SPEC -o REPORT`: the thesis's Tables 5.1-5.3."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.table import Table

from slipkit.commands.replay import parse_rate
from slipkit.errors import CliError

if TYPE_CHECKING:  # imported where used: `slipkit --help` skips numpy and the detectors
    from detectors.base import Detector
    from detectors.evaluate import Evaluation
    from detectors.metrics import OutputStream
    from detectors.trialrun import OutputSource, TrialSamples


_err = Console(stderr=True, highlight=False)


def _load_detector(spec: str, model: Path | None) -> Detector:
    """The detector a spec names, its model file checked (`detectors.registry`)."""
    from detectors.registry import load_detector

    return load_detector(spec, model)


def replay_outputs(rate: float | None) -> OutputSource:
    """A detector's outputs over a trial, measured as the thesis did: the trial replayed through the
    recorder's own loop at `rate` (None: as fast as possible) with the detector live beside it, in
    its own process; each answer is stamped with its window's last sample and its predict time."""

    def outputs(path: Path, samples: TrialSamples, detector: Detector) -> OutputStream:
        del samples  # the replay reads the trial itself
        from detectors.live import LiveDetector
        from detectors.metrics import OutputStream
        from recorder.errors import ReplayError
        from recorder.replay import replay_trials
        from schemas.detection import DetectorOutputRows

        answers: list[DetectorOutputRows] = []

        class Answers:  # a replay consumer that keeps the detector's answers
            def on_sync_batch(self, batch: object) -> None:
                del batch

            def on_detector_output(self, rows: DetectorOutputRows) -> None:
                answers.append(rows)

        with LiveDetector(detector) as live:
            try:
                replay_trials([path], rate=rate, consumers=[Answers()], detector=live)
            except ReplayError as exc:
                raise CliError(f"{exc} (--latency offline measures latency without a replay)") from exc
            if live.failure is not None:
                raise CliError(f"{path}: the detector stopped during its replay ({live.failure})")
        rows = DetectorOutputRows.concatenate(answers)
        return OutputStream.of(rows.stamp_ns, rows.probability, rows.inference_ns)

    return outputs


def parse_baseline(text: str) -> tuple[str, Path | None]:
    """`psd`, `psd:MODEL`, `module:attr` or `module:attr:MODEL`."""
    from detectors.registry import SHIPPED

    parts = text.split(":")
    head = 1 if parts[0] in SHIPPED else 2
    spec = ":".join(parts[:head])
    rest = ":".join(parts[head:])
    return spec, Path(rest) if rest else None


def _is_dataset(inputs: list[Path]) -> bool:
    return len(inputs) == 1 and inputs[0].is_dir() and (inputs[0] / "card.json").is_file()


def _check_output(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise CliError(f"-o {out}: exists and is not a directory; choose a new report directory")


def print_table(evaluations: list[Evaluation], console: Console) -> None:
    """Table 5.1 of the detector and its baselines."""
    from detectors.report import TABLE_5_1_HEADER, table_5_1_rows

    table = Table(title="classification (weighted, %)", show_edge=False, header_style="bold")
    for k, column in enumerate(TABLE_5_1_HEADER):
        table.add_column(column, justify="left" if k == 0 else "right")
    for row in table_5_1_rows(evaluations):
        table.add_row(*row)
    console.print(table)


def register(app: typer.Typer) -> None:
    """Add the `evaluate` command to the CLI."""

    @app.command("evaluate")
    def evaluate(  # noqa: PLR0917  # one parameter per command-line option
        inputs: Annotated[
            list[Path],
            typer.Argument(
                metavar="DATASET|TRIAL",
                help="A dataset directory written by `slipkit export` (its test split), or trial "
                "files / directories (every valid window, no balancing).",
            ),
        ],
        detector_spec: Annotated[
            str,
            typer.Option(
                "--detector", metavar="SPEC", help="A shipped detector (psd, tcn) or module:attribute."
            ),
        ],
        output: Annotated[
            Path, typer.Option("--output", "-o", help="Report directory: report.md, report.json, output.png.")
        ],
        model: Annotated[
            Path | None, typer.Option("--model", metavar="FILE", help="The detector's model file (.npz).")
        ] = None,
        baseline: Annotated[
            list[str] | None,
            typer.Option(
                metavar="SPEC[:MODEL]",
                help="A detector to compare in Table 5.1 (repeatable), e.g. psd:psd.npz.",
            ),
        ] = None,
        trials: Annotated[
            Path | None,
            typer.Option(
                "--trials",
                metavar="DIR",
                help="Where a dataset's source trials are (found by sha256), for the detection latency.",
            ),
        ] = None,
        rate: Annotated[
            str, typer.Option(metavar="1|max", help="Replay pace for the latency: 1 = real time, or max.")
        ] = "1",
        latency: Annotated[
            str,
            typer.Option(
                metavar="replay|offline",
                help="How latency is measured: replay each trial through the recorder's loop with the "
                "detector live (the thesis's way; needs trials with raw streams), or offline, the "
                "detector slid over the labelled samples with its predict time added.",
            ),
        ] = "replay",
    ) -> None:
        """Evaluate a slip detector as the thesis did: weighted accuracy/precision/recall/F1 (Table 5.1),
        F1 per condition (5.2), detection latency per condition (5.3), inference time, and a plot of
        true label vs detector output over one trial.

        A slip is registered after two consecutive outputs >= 0.5; the report states every rule.
        """
        from detectors.evaluate import check_input, evaluate_dataset, evaluate_trials, read_card
        from detectors.report import write_report
        from labeller.sources import find_trials
        from slipkit.commands.export import RichProgress

        pace = parse_rate(rate)
        _check_output(output)
        dataset = _is_dataset(inputs)
        window = 100  # trials are windowed as `slipkit export` does by default
        if dataset:
            # A dataset without a test split is refused before any work.
            window = int(read_card(inputs[0])["config"]["window"]["length"])
            paths: list[Path] = []
        else:
            missing = [p for p in inputs if not p.exists()]
            if missing:
                raise CliError(f"{missing[0]}: no such file or directory")
            paths = find_trials(inputs).paths
            if not paths:
                raise CliError(
                    f"no dataset (a directory with card.json) or trial files (*.mcap) in "
                    f"{', '.join(str(p) for p in inputs)}"
                )
        detectors = [(detector_spec, _load_detector(detector_spec, model))]
        for text in baseline or ():
            spec, path = parse_baseline(text)
            detectors.append((spec, _load_detector(spec, path)))
        for _, detector in detectors:
            check_input(detector, window)  # a model for other windows or channels, before any work
        if latency not in ("replay", "offline"):
            raise CliError(f"--latency must be replay or offline, got {latency!r}", exit_code=2)
        outputs = replay_outputs(pace) if latency == "replay" else None
        results = []
        with RichProgress(_err) as progress:
            for _, detector in detectors:
                if dataset:
                    result = evaluate_dataset(
                        inputs[0], detector, trials_dir=trials, rate=pace, outputs=outputs, progress=progress
                    )
                else:
                    result = evaluate_trials(paths, detector, rate=pace, outputs=outputs, progress=progress)
                results.append(result)
        written = write_report(output, results[0], results[1:])
        console = Console()
        print_table(results, console)
        lat = results[0].latency
        if lat.overall is not None:
            o = lat.overall
            found = (
                f"mean {o.mean_ms:.0f} ms over {o.detected} detected transitions"
                if o.detected
                else "no transition detected"
            )
            console.print(
                f"detection latency: {found}, {o.missed} of {o.transitions} missed; "
                f"inference p99 {results[0].inference.p99_ms:.3f} ms per window"
            )
        else:
            console.print(f"detection latency {lat.skipped}")
        _err.print(f"wrote {', '.join(str(p) for p in written)}")
