"""Built-in detectors, registered exactly as a third-party plugin registers its stages."""

from fuzzyh_batch import hookimpl


@hookimpl
def register_detectors(register):
    pass
