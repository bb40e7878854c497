"""Domain errors: raised where bad input enters, naming the file, field or value."""

from __future__ import annotations


class F1MarlError(Exception):
    """Base class of every error this package raises on purpose."""


class TrackFormatError(F1MarlError, ValueError):
    """A track file (or track data) is malformed; the message names file and line/field."""


class TrackNotFoundError(F1MarlError, FileNotFoundError):
    """A track name could not be resolved; the message lists every place looked in."""


class InvalidParameterError(F1MarlError, ValueError):
    """A vehicle parameter or scenario field is unknown, non-finite or of the wrong sign."""


class ScenarioError(F1MarlError, ValueError):
    """A scenario file is malformed; the message names the file and the field."""
