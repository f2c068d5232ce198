"""Errors of the bag importer: all are `RecorderError`s, each also the built-in it resembles."""

from __future__ import annotations

from recorder.errors import RecorderError


class BagImportError(RecorderError):
    """Base of every error raised while importing a ROS bag."""


class BagReadError(BagImportError, ValueError):
    """The bag cannot be read: not a bag, unindexed, truncated or otherwise corrupt."""


class UnknownTypeError(BagImportError, TypeError):
    """A topic's message type has no definition in the bag, or no fields we know how to map."""


class MissingTopicError(BagImportError, LookupError):
    """A stream has no topic: a `--map` names a topic the bag lacks, or no default matched."""


class NoVelocitySourceError(MissingTopicError):
    """The bag has no velocity source, so no robot state can be built."""


class MappingSyntaxError(BagImportError, ValueError):
    """A `--map STREAM=TOPIC` option is malformed or names an unknown stream."""
