"""`--detector SPEC [--model FILE]` of `slipkit record` and `slipkit run`: a live slip detector
beside the recording, its answers on /detector/output and its identity in each trial's metadata."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from slipkit.errors import CliError

if TYPE_CHECKING:
    from detectors.base import Detector
    from detectors.live import LiveDetector

DETECTOR_HELP = (
    "Run a slip detector live beside the recording (psd, tcn, or module:attribute); its answers go "
    "on /detector/output and its identity into the trial's `detector` record. It runs in its own "
    "process: it can never slow the recording, and its failure never costs a sample."
)
MODEL_HELP = "The detector's model file (.npz, from `slipkit train`)."


def load(spec: str | None, model: Path | None) -> Detector | None:
    """The detector the options name (None without --detector); a bad spec or model file is one
    error line."""
    if spec is None:
        if model is not None:
            raise CliError("--model is the model file of a --detector; give --detector too")
        return None
    from detectors.registry import load_detector

    return load_detector(spec, model)


@contextlib.contextmanager
def live_detector(spec: str | None, model: Path | None) -> Iterator[LiveDetector | None]:
    """The running detector (None without --detector); its process ends with the context."""
    detector = load(spec, model)
    if detector is None:
        yield None
        return
    from detectors.live import LiveDetector

    with LiveDetector(detector) as live:
        identity = detector.identity
        model_text = (
            f", model {identity.model_path} (sha256 {identity.model_sha256[:12]})"
            if identity.model_path
            else ""
        )
        typer.echo(f"detector {identity.name}{model_text}: running live, window {live.window}", err=True)
        yield live


def detector_summary(live: LiveDetector | None) -> list[str]:
    """What the detector did in the last trial, for the terminal."""
    if live is None:
        return []
    if live.failure is not None:
        return [f"detector: stopped ({live.failure}); the recording went on without it"]
    c = live.counters()
    return [
        f"detector: {c['answered']} of {c['offered']} windows answered ({c['dropped']} dropped while it "
        f"lagged, {c['unanswered']} unanswered at the end), predict p99 {c['predict_p99_us'] / 1000:.1f} ms, "
        f"answered {c['answer_delay_p50_us'] / 1000:.1f} ms after its sample (median)"
    ]
