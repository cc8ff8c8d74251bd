"""The plugin hooks: one register-style hook per stage kind.

A plugin implements any of these with ``@fuzzyh_batch.hookimpl`` and calls ``register`` once
per stage it provides::

    @hookimpl
    def register_detectors(register):
        register("blob", BlobDetector, description="...", params=BlobParams)

``register(name, factory, *, description, params)``: ``factory(params)`` builds a fresh stage
from a validated instance of ``params`` (a :class:`fuzzyh_batch.params.StageParams` subclass).
The built-in stages are registered this way too, through the entry point group
``fuzzyh_batch``.
"""

import pluggy

PROJECT = "fuzzyh_batch"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def register_readers(register):
    """Register readers: stages that turn one recording into a stream of frames."""


@hookspec
def register_detectors(register):
    """Register detectors: stages that find objects in a frame."""


@hookspec
def register_rail_finders(register):
    """Register rail finders: stages that find the two rails in a frame."""


@hookspec
def register_estimators(register):
    """Register distance estimators: stages that give each detection a distance in metres."""


@hookspec
def register_trackers(register):
    """Register trackers: stages that follow objects from frame to frame and, at the end of a
    recording, give each track's smoothed distances."""


@hookspec
def register_writers(register):
    """Register writers: stages that write a recording's results to files."""
