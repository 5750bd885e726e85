"""The one exception hierarchy of grasp_bench; the CLI turns each into a one-line message."""

from __future__ import annotations


class GraspBenchError(Exception):
    """Base of every error grasp_bench raises on purpose.

    The message is one line that names the file or field, what was expected, what was found,
    and how to fix it.
    """


class ConfigError(GraspBenchError):
    """A preset, recipe or option is unknown or malformed."""


class JobFileError(GraspBenchError):
    """A job file of a generation's work folder is damaged or belongs to another job."""


class SchemaError(GraspBenchError):
    """A file does not follow its declared layout."""


class ChecksumError(GraspBenchError):
    """A file's sha256 (or a content hash) differs from the recorded one."""


class SplitError(GraspBenchError):
    """Predictions or a request do not match a dataset split."""


class BadMeshError(GraspBenchError):
    """A mesh cannot be made usable (empty, NaN, zero volume, not repairable to watertight)."""


class MissingDependencyError(GraspBenchError):
    """An optional package is needed here and not installed; the message names it."""


class DownloadError(GraspBenchError):
    """A dataset cannot be fetched or unpacked (no mirror answers, an unsafe archive)."""
