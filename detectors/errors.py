"""The detectors package's errors: one base, each subclassing the built-in it resembles."""

from __future__ import annotations


class DetectorError(Exception):
    """Base of every error raised by a detector, its loader, training or evaluation."""


class DetectorSpecError(DetectorError, ValueError):
    """A `--detector` spec names no shipped detector and does not import as `module:attribute`."""


class ModelFileError(DetectorError, ValueError):
    """A model file is missing, unreadable, of another detector, or for another window or channels."""


class DatasetError(DetectorError, ValueError):
    """A dataset to train on is missing, lacks a split, or its arrays disagree."""


class TrainingError(DetectorError, RuntimeError):
    """Training cannot run (the optional extra is missing) or did not produce a model."""


class EvaluationError(DetectorError):
    """An evaluation cannot run: a dataset without a test split, trials not found, no windows."""
