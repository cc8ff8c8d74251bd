"""Mamdani fuzzy inference: a system description, a fast vectorised engine, and the
conversion to scikit-fuzzy's control API (the reference the engine is tested against).

>>> from fuzzyh_batch.fuzzy import FuzzySet, FuzzyVariable, FuzzyRule, MamdaniSystem, MamdaniEngine
>>> engine = MamdaniEngine(system)
>>> kd = engine.evaluate(dh_metres, v_rows)      # (N,) crisp outputs, one per input pair
"""

from fuzzyh_batch.fuzzy.engine import MamdaniEngine
from fuzzyh_batch.fuzzy.system import FuzzyRule, FuzzySet, FuzzySystemError, FuzzyVariable, MamdaniSystem

_REFERENCE = ("skfuzzy_control_system", "skfuzzy_simulation")


def __getattr__(name: str):
    # the scikit-fuzzy reference on first use only: skfuzzy.control imports matplotlib.pyplot,
    # about a second that every command loading the estimators would pay otherwise
    if name in _REFERENCE:
        from fuzzyh_batch.fuzzy import reference

        return getattr(reference, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "FuzzyRule",
    "FuzzySet",
    "FuzzySystemError",
    "FuzzyVariable",
    "MamdaniEngine",
    "MamdaniSystem",
    "skfuzzy_control_system",
    "skfuzzy_simulation",
]
