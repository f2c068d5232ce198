"""`--detector NAME`: a shipped detector (`psd`, `tcn`) or a plug-in named `module:attribute`.

A plug-in's attribute is a class or factory, called as `attribute(model)` (model: the model file's
Path or None), that returns an object satisfying `detectors.base.Detector`. Every way this can
fail is one DetectorSpecError line (the spec) or ModelFileError line (the model file).
"""

from __future__ import annotations

import importlib
import logging
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import cast

from detectors.base import N_CHANNELS, Detector
from detectors.errors import DetectorError, DetectorSpecError, ModelFileError

log = logging.getLogger(__name__)
SHIPPED = ("psd", "tcn")


def _shipped(name: str, model: Path | None, window: int | None) -> Detector:
    if model is None:
        raise ModelFileError(
            f"--detector {name} needs a model file (train one with `slipkit train --detector {name}`)"
        )
    if name == "psd":
        from detectors.psd import PsdDetector

        return PsdDetector.load(model, window=window)
    from detectors.tcn import TcnDetector

    return TcnDetector.load(model, window=window)


def _attribute(spec: str) -> Callable[[Path | None], object]:
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise DetectorSpecError(
            f"--detector {spec!r}: not a shipped detector ({', '.join(SHIPPED)}) nor module:attribute"
        )
    try:
        module = _import(module_name)
    except Exception as exc:  # a plug-in may fail to import in any way; the user sees one line
        raise DetectorSpecError(
            f"--detector {spec!r}: cannot import {module_name!r}: {type(exc).__name__}: {exc}"
        ) from exc
    target: object = module
    for part in attr.split("."):
        if not hasattr(target, part):
            raise DetectorSpecError(f"--detector {spec!r}: module {module_name!r} has no attribute {attr!r}")
        target = getattr(target, part)
    if not callable(target):
        raise DetectorSpecError(f"--detector {spec!r}: {attr!r} is not a class or factory")
    return target


def _import(module_name: str) -> ModuleType:
    """The plug-in's module, found from the current directory too (as `python -m` would): the
    `slipkit` console script does not put it on the path, and a lab's detector usually lives there."""
    here = str(Path.cwd())
    if here in sys.path or "" in sys.path:
        return importlib.import_module(module_name)
    sys.path.insert(0, here)
    try:
        return importlib.import_module(module_name)
    finally:
        sys.path.remove(here)


def _check(spec: str, detector: object) -> Detector:
    try:
        conforms = isinstance(detector, Detector)  # reads the properties: a plug-in's may raise
    except Exception as exc:
        raise DetectorSpecError(
            f"--detector {spec!r}: reading its protocol failed: {type(exc).__name__}: {exc}"
        ) from exc
    if not conforms:
        raise DetectorSpecError(
            f"--detector {spec!r}: returned {type(detector).__name__!r}, not a detector "
            "(needs .input, .identity and .predict(windows))"
        )
    checked = cast(Detector, detector)
    try:
        window = int(checked.input.window)
        channels = tuple(checked.input.channels)
    except Exception as exc:  # a broken property of a plug-in
        raise DetectorSpecError(
            f"--detector {spec!r}: its .input is unusable: {type(exc).__name__}: {exc}"
        ) from exc
    if window < 1 or any(not 0 <= c < N_CHANNELS for c in channels) or not channels:
        raise DetectorSpecError(
            f"--detector {spec!r}: its input (window {window}, channels {list(channels)}) is not "
            f"windows of >= 1 sample over channels 0..{N_CHANNELS - 1}"
        )
    return checked


def load_detector(spec: str, model: Path | None, *, window: int | None = None) -> Detector:
    """The detector `spec` names, with its model file; `window` (if given) is the window length the
    caller feeds, and a model for another length is refused."""
    spec = spec.strip()
    detector: object
    if spec in SHIPPED:
        detector = _shipped(spec, model, window)
    else:
        factory = _attribute(spec)
        try:
            detector = factory(model)
        except DetectorError:
            raise
        except Exception as exc:  # the plug-in's own failure, reported in its words
            raise DetectorSpecError(
                f"--detector {spec!r}: creating it failed: {type(exc).__name__}: {exc}"
            ) from exc
    checked = _check(spec, detector)
    if window is not None and checked.input.window != window:
        raise ModelFileError(
            f"--detector {spec!r}: reads windows of {checked.input.window} samples, not {window}"
        )
    log.debug("loaded detector %s (%s)", spec, checked.identity.model_path or "no model file")
    return checked
