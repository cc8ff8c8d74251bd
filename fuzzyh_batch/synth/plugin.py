"""The `synthetic` reader: renders a scenario on the fly, registered as any plugin is."""

from fuzzyh_batch import hookimpl


@hookimpl
def register_readers(register):
    # imported here so that listing plugins does not pay for the renderer's imports
    from fuzzyh_batch.synth.reader import SyntheticParams, SyntheticReader

    register(
        "synthetic",
        SyntheticReader,
        description="renders a synthetic scenario (shipped name or YAML file) on the fly, with exact ground truth",
        params=SyntheticParams,
    )
