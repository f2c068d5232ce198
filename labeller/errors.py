"""The labeller package's errors: one base, each subclassing the built-in it resembles."""

from __future__ import annotations


class LabellerError(Exception):
    """Base of every error raised by the labeller and the dataset exporter."""


class LabelConfigError(LabellerError, ValueError):
    """A labelling, windowing, splitting or export setting is out of range."""


class FrameError(LabellerError, ValueError):
    """A samples frame lacks a column the labeller needs, or holds unusable values."""


class UnusableTrialError(LabellerError, ValueError):
    """A trial cannot go into a dataset: partial, corrupt, without /sync/sample or metadata."""


class MarkedBadError(UnusableTrialError):
    """The operator marked the trial bad (`slipkit mark --bad`): exports leave it out unless asked.

    `note` is the review's note (an attribute: it travels with the error to a cluster's client)."""

    def __init__(self, message: str, note: str = "") -> None:
        super().__init__(message)
        self.note = note


class MixedRateError(LabellerError, ValueError):
    """The trials of one export have different frame rates (and no common rate was asked for)."""


class InvalidSamplesError(LabellerError, ValueError):
    """Strict mode refuses trials with invalid (non-finite) samples."""


class DatasetExistsError(LabellerError, FileExistsError):
    """Refusing to write a dataset into a directory that already holds files."""


class DatasetWriteError(LabellerError, OSError):
    """The dataset cannot be written: the disk is full, the folder is read-only or not there."""


class DatasetSplitError(LabellerError, FileNotFoundError):
    """A dataset has no such split in its npy export (or no npy export at all)."""


class DatasetFileError(LabellerError, ValueError):
    """A dataset's npy files are missing, malformed, or disagree with each other."""


class CatalogError(LabellerError, ValueError):
    """A catalogue cannot be read or written, a filter is invalid, or a row no longer matches its file."""


class ClusterError(LabellerError, RuntimeError):
    """`--cluster`: Dask is not installed, no scheduler answers, or the cluster failed the export."""
