"""The `synthetic` reader: renders a scenario on the fly, registered as any plugin is."""

from fuzzyh_batch import hookimpl


@hookimpl
def register_readers(register):
    pass
