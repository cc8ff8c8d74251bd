"""Built-in estimators, registered exactly as a third-party plugin registers its stages."""

from fuzzyh_batch import hookimpl


@hookimpl
def register_estimators(register):
    pass
