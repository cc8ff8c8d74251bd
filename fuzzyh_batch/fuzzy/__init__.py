"""Mamdani fuzzy inference: a system description, a fast vectorised engine, and the
conversion to scikit-fuzzy's control API (the reference the engine is tested against).

>>> from fuzzyh_batch.fuzzy import FuzzySet, FuzzyVariable, FuzzyRule, MamdaniSystem, MamdaniEngine
>>> engine = MamdaniEngine(system)
>>> kd = engine.evaluate(dh_metres, v_rows)      # (N,) crisp outputs, one per input pair
"""

from fuzzyh_batch.fuzzy.engine import MamdaniEngine
from fuzzyh_batch.fuzzy.reference import skfuzzy_control_system, skfuzzy_simulation
from fuzzyh_batch.fuzzy.system import FuzzyRule, FuzzySet, FuzzySystemError, FuzzyVariable, MamdaniSystem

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
