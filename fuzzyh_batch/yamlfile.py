"""YAML parsed with libyaml where PyYAML has it: a calibration file takes 13 ms to parse in
pure Python against 1.6 ms, and a pipeline's stages parse theirs several times over when a
recording starts (about 0.1 s of every recording of the paper-site pipeline)."""

from __future__ import annotations

import yaml

_FAST_LOADER = getattr(yaml, "CSafeLoader", None)


def safe_load(text: str):
    """``yaml.safe_load(text)``: the same objects, and on bad input the same error, the pure
    Python parser's (its messages say where, as users and tests read them)."""
    if _FAST_LOADER is not None:
        try:
            return yaml.load(text, Loader=_FAST_LOADER)
        except yaml.YAMLError:
            pass  # parsed again below, for the pure Python parser's message
    return yaml.safe_load(text)
