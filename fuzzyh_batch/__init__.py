"""fuzzyh-batch: offline batch analysis of recorded railway thermal-camera footage."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("fuzzyh-batch")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

from fuzzyh_batch.hookspecs import hookimpl  # noqa: E402  (the one thing a plugin imports)

__all__ = ["__version__", "hookimpl"]
