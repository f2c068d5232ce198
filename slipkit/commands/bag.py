"""`slipkit import` (legacy ROS bags → trials) and `slipkit export-bag` (trials → ROS 2 bags)."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from recorder.bagimport import (
    DEFAULT_TOPICS,
    STREAMS,
    ImportOptions,
    import_bags,
    parse_map_options,
)
from recorder.bagimport.columns import VELOCITY_FRAMES
from recorder.bagimport.convert import TRIAL_PER
from recorder.sync import SYNC_MODES
from schemas.bagexport import export_trial
from schemas.vocabulary import radii_text
from slipkit.errors import CliError
from slipkit.outdir import output_directory
from slipkit.trialfiles import local_files
from slipkit.version import git_revision

_MAP_HELP = (
    "Use TOPIC for STREAM (repeatable); STREAM is one of "
    + ", ".join(STREAMS)
    + ". `STREAM=` ignores a stream. Defaults: "
    + "; ".join(f"{s}: {', '.join(t[:3])}{', ...' if len(t) > 3 else ''}" for s, t in DEFAULT_TOPICS.items())
    + " (else the only topic of a matching type)."
)


class _Bar:
    """`ImportProgress` on a rich progress bar (stderr)."""

    def __init__(self, progress: Progress) -> None:
        self._progress = progress
        self._task: TaskID | None = None

    def phase(self, label: str, total: int) -> None:
        if self._task is not None:
            self._progress.update(self._task, completed=self._progress.tasks[-1].total)
        self._task = self._progress.add_task(label, total=max(total, 1))

    def advance(self, n: int) -> None:
        if self._task is not None and n:
            self._progress.advance(self._task, n)


def _progress(console: Console) -> Progress:
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=False,
        disable=not console.is_terminal,
    )


def register(app: typer.Typer) -> None:
    @app.command("import")
    def import_command(  # noqa: PLR0917  # one parameter per command-line option
        bags: Annotated[
            list[Path],
            typer.Argument(
                help="ROS 1 .bag files, ROS 2 bag directories, or ROS 2 .mcap/.db3 storage files."
            ),
        ],
        out_dir: Annotated[
            Path, typer.Option("-o", "--out-dir", help="Directory for the trial files (created if missing).")
        ],
        mapping: Annotated[
            list[str] | None, typer.Option("--map", metavar="STREAM=TOPIC", help=_MAP_HELP)
        ] = None,
        trial_per: Annotated[
            str, typer.Option("--trial-per", help="One trial per bag, or per segment between tactile gaps.")
        ] = "bag",
        gap_s: Annotated[
            float,
            typer.Option(
                "--gap-s",
                help="With --trial-per segment: a gap without tactile data longer "
                "than this [s] starts a new trial.",
            ),
        ] = 1.0,
        join: Annotated[
            bool,
            typer.Option(
                "--join",
                help="Treat all BAGs as one recording (split files, or tactile and "
                "robot recorded apart), merged in time.",
            ),
        ] = False,
        velocity_frame: Annotated[
            str,
            typer.Option(
                "--velocity-frame",
                help="Frame of the bag's twist: base (as UR drivers publish) or "
                "sensor (rotated into the base frame with the pose; identity without one).",
            ),
        ] = "base",
        sync: Annotated[
            str,
            typer.Option(
                "--sync", help="Robot state at each frame: interpolate (bracketing samples) or last."
            ),
        ] = "interpolate",
        surface: Annotated[str, typer.Option("--surface", help="planar, sphere or cylinder.")] = "planar",
        surface_radius_m: Annotated[
            float | None,
            typer.Option("--surface-radius-m", help=f"Radius [m] (default: {radii_text()})."),
        ] = None,
        surface_axis: Annotated[
            str | None, typer.Option("--surface-axis", help="Cylinder axis: x or y.")
        ] = None,
        material: Annotated[
            str, typer.Option("--material", help="Surface material, e.g. plastic, foam.")
        ] = "unknown",
        unit: Annotated[
            int, typer.Option("--unit", help="Board row (0..7) whose 6 columns feed /sync/sample.")
        ] = 0,
        notes: Annotated[str, typer.Option("--notes", help="Free text stored in each trial's notes.")] = "",
        jobs: Annotated[
            int,
            typer.Option(
                "--jobs",
                "-j",
                help="Worker processes, one recording each (0: one per CPU, at most one per bag).",
            ),
        ] = 0,
    ) -> None:
        """Import legacy recordings (takktile_ros + UR driver topics) as slipkit trials.

        Message definitions come from each bag, so every takktile_ros Raw/Touch variant works
        (int32[] or float32[], with or without a header). Each bag is replayed through the
        recorder's own handlers and synchronising loop: one /sync/sample per tactile message, with
        the robot state interpolated at its time. Bags with only /takktile/calibrated get zeroed
        counts and NaN kPa (no coefficients in takktile_ros bags).
        """
        if jobs < 0:
            raise CliError(f"--jobs must be >= 0 (0: one per CPU), got {jobs}")
        if trial_per not in TRIAL_PER:
            raise CliError(f"--trial-per must be bag or segment, got {trial_per!r}")
        if velocity_frame not in VELOCITY_FRAMES:
            raise CliError(f"--velocity-frame must be base or sensor, got {velocity_frame!r}")
        if sync not in SYNC_MODES:
            raise CliError(f"--sync must be interpolate or last, got {sync!r}")
        options = ImportOptions(
            out_dir=out_dir,
            overrides=parse_map_options(mapping or []),
            trial_per=trial_per,
            join=join,
            gap_s=gap_s,
            velocity_frame=velocity_frame,
            sync_mode=sync,
            unit=unit,
            surface=surface,
            surface_radius_m=surface_radius_m,
            surface_axis=surface_axis,
            material=material,
            notes=notes,
            git_revision=git_revision(),
        )
        output_directory(out_dir, "--out-dir")
        console = Console(stderr=True, highlight=False)
        started = time.perf_counter()
        with _progress(console) as progress:
            trials = import_bags(bags, options, _Bar(progress), jobs=jobs or os.cpu_count() or 1)
        elapsed = time.perf_counter() - started
        samples = sum(t.samples for t in trials)
        for trial in trials:
            typer.echo(
                f"{trial.path}: {trial.samples} samples, {trial.duration_s:.1f} s "
                f"(from {', '.join(str(b) for b in trial.bags)})"
            )
        recorded_s = sum(t.duration_s for t in trials)
        console.print(
            f"imported {len(trials)} trial(s), {samples} samples in {elapsed:.2f} s "
            f"({samples / elapsed:,.0f} samples/s, {recorded_s / elapsed:,.0f}x real time)"
            if elapsed > 0
            else f"imported {len(trials)} trial(s)"
        )

    @app.command("export-bag")
    def export_bag_command(
        names: Annotated[
            list[str],
            typer.Argument(metavar="TRIALS", help="Trial files (NAME.mcap), as paths or fsspec URLs."),
        ],
        out_dir: Annotated[
            Path, typer.Option("-o", "--out-dir", help="Directory for the bags (created if missing).")
        ],
        compress: Annotated[bool, typer.Option("--compress/--no-compress", help="zstd chunks.")] = True,
    ) -> None:
        """Write each trial as a ROS 2 bag: OUT_DIR/NAME/ with metadata.yaml and NAME.mcap (MCAP storage).

        Messages are copied as recorded (CDR, stamped with their log time); the slipkit_msgs
        definitions travel inside the bag, so rosbags, Foxglove and `ros2 bag info` read it.
        """
        output_directory(out_dir, "--out-dir")
        console = Console(stderr=True, highlight=False)
        with _progress(console) as progress:
            bar = _Bar(progress)
            for trial in local_files(names):
                bar.phase(f"exporting {trial.name}", 1)
                result = export_trial(trial, out_dir, compress=compress)
                bar.advance(1)
                typer.echo(f"{result.bag}: {result.messages} messages on {len(result.topics)} topics")
