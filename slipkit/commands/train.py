"""`slipkit train`: fit a shipped detector on an exported dataset and save its model file."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Annotated, Self

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeElapsedColumn
from rich.table import Table

if TYPE_CHECKING:  # the command imports detectors (SciPy) only when it runs, not for `--help`
    from detectors.train import EpochStats, TrainResult


class Trainable(StrEnum):
    TCN = "tcn"
    PSD = "psd"


class EpochProgress:
    """One rich bar over the epochs (at most `epochs`; early stopping ends it sooner), on stderr."""

    def __init__(self, console: Console, epochs: int) -> None:
        self._progress = Progress(
            TextColumn("epoch"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[figures]}"),
            TimeElapsedColumn(),
            console=console,
        )
        self._epochs = epochs
        self._task: TaskID | None = None

    def __enter__(self) -> Self:
        return self

    def on_start(self, train_windows: int, val_windows: int) -> None:
        # Started only once the dataset checks passed: a refused dataset prints its error alone.
        self._progress.start()
        self._task = self._progress.add_task("train", total=self._epochs, figures="compiling…")
        self._progress.console.print(
            f"training on {train_windows} windows, validating on {val_windows}", markup=False
        )

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._progress.stop()

    def on_epoch(self, stats: EpochStats) -> None:
        figures = (
            f"loss {stats.train_loss:.4f} acc {stats.train_accuracy:.3f} | val loss {stats.val_loss:.4f} "
            f"acc {stats.val_accuracy:.3f} | best {stats.best_epoch}"
        )
        if self._task is not None:
            self._progress.update(self._task, completed=stats.epoch, figures=figures)
        self._progress.console.print(
            f"epoch {stats.epoch:3d}: {figures} ({stats.seconds:.1f} s)", markup=False
        )


def render(result: TrainResult, console: Console) -> None:
    """The model file and its training card's headline figures."""
    card = result.card
    table = Table(title=f"{card['detector']} model {result.path}", show_edge=False, header_style="bold")
    table.add_column("field")
    table.add_column("value", justify="right")
    rows: list[tuple[str, str]] = [
        ("sha256", result.sha256[:16]),
        ("dataset sha256", card["dataset_sha256"][:16]),
    ]
    if card["detector"] == "psd":
        rows += [
            ("band", f"{card['band_hz'][0]:g}-{card['band_hz'][1]:g} Hz"),
            ("threshold", f"{card['threshold']:.4g} counts²"),
            ("train F1", f"{card['train_f1']:.3f}"),
            ("val F1", f"{card['val_f1']:.3f}"),
        ]
    else:
        rows += [
            ("parameters", str(card["parameters"])),
            ("epochs run", f"{card['epochs_run']} of {card['epochs']}"),
            ("best epoch", str(card["best_epoch"])),
            ("val loss", f"{card['best_val_loss']:.4f}"),
            ("val accuracy", f"{card['best_val_accuracy']:.3f}"),
        ]
    rows += [
        ("train / val windows", f"{card['train_windows']} / {card['val_windows']}"),
        ("wall", f"{card['wall_s']:.1f} s"),
    ]
    for field, value in rows:
        table.add_row(field, value)
    console.print(table)


def register(app: typer.Typer) -> None:
    @app.command("train")
    def train_command(
        dataset: Annotated[
            Path,
            typer.Argument(help="Dataset directory written by `slipkit export` (with npy train and val)."),
        ],
        output: Annotated[Path, typer.Option("--output", "-o", help="Model file to write (.npz).")],
        *,
        detector: Annotated[
            Trainable,
            typer.Option(help="tcn: the thesis network (needs slipkit[train]); psd: the threshold sweep."),
        ] = Trainable.TCN,
        epochs: Annotated[int, typer.Option(help="Most epochs to train (tcn).")] = 60,
        seed: Annotated[
            int, typer.Option(help="Seed of the initial weights, shuffling and augmentation.")
        ] = 0,
        patience: Annotated[
            int, typer.Option(help="Stop after this many epochs without a lower validation loss (tcn).")
        ] = 8,
        batch_size: Annotated[
            int, typer.Option("--batch-size", help="Windows per training step (tcn).")
        ] = 128,
        centre: Annotated[
            bool,
            typer.Option(
                "--centre/--no-centre",
                help="Remove each window's per-channel mean before normalising (tcn): the load level "
                "follows the normal force, not slip.",
            ),
        ] = True,
        force: Annotated[bool, typer.Option("--force", help="Replace the model file if it exists.")] = False,
    ) -> None:
        """Train a detector on a dataset's train split (early stopping on val) and save its model file.

        The model file holds the weights or threshold, the input normalisation and a training card
        (dataset hash, seed, epochs, curves); the commands that take `--detector tcn|psd` load it.
        """
        from detectors.train import TrainConfig, train

        config = TrainConfig(
            detector=str(detector),
            epochs=epochs,
            seed=seed,
            patience=patience,
            batch_size=batch_size,
            centre=centre,
        )
        status = Console(stderr=True, highlight=False)
        if detector is Trainable.TCN:
            with EpochProgress(status, epochs) as progress:
                result = train(dataset, output, config, overwrite=force, progress=progress)
        else:
            result = train(dataset, output, config, overwrite=force)
        render(result, Console(highlight=False))
