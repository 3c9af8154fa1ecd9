"""Errors of the dataset layer, rooted in the one lag-hw hierarchy (:mod:`lag_hw.errors`)."""

from __future__ import annotations

from lag_hw.errors import LagHwError


class DatasetError(LagHwError):
    """A dataset could not be opened, written or read as asked."""


class DatasetNotFoundError(DatasetError, FileNotFoundError):
    """The dataset path does not exist."""


class NotADatasetError(DatasetError, ValueError):
    """The path exists but holds no lag-hw dataset header."""


class SchemaVersionError(DatasetError, ValueError):
    """The dataset was written with a layout version this code does not read."""


class SchemaMismatchError(DatasetError, ValueError):
    """A schema or a recorded sample does not match the dataset's schema (dof, cameras, image size)."""


class DatasetLockedError(DatasetError):
    """Another live process holds the dataset's writer lock."""


class RecordingError(DatasetError, ValueError):
    """A sample was rejected by the recorder (time going backwards, bad shape, episode not open)."""
