"""Errors the user sees as one clear line."""


class FuzzyhError(Exception):
    """Base of every error that is shown to the user as one line, without a traceback."""


class PipelineError(FuzzyhError):
    """A pipeline file, a stage or a parameter is wrong (exit code 2)."""


class PluginError(FuzzyhError):
    """Plugins conflict or misbehave, e.g. two register the same stage name (exit code 2)."""


class StageError(FuzzyhError):
    """A stage cannot work with the data or files it was given (fails that recording)."""


class RecordingError(StageError):
    """A recording cannot be opened or read at all."""


class CalibrationError(FuzzyhError):
    """Rail marks or a calibration file are unusable (degenerate, inconsistent, malformed)."""


class ExecutorError(FuzzyhError):
    """The batch cannot be run where it was sent: Dask missing, a scheduler out of reach,
    workers without fuzzyh-batch, a plugin or the output folder (exit code 2)."""
