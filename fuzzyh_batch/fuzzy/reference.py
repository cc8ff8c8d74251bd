"""The same system as scikit-fuzzy's control API: the reference the fast engine must equal.

``skfuzzy.control`` evaluates a Mamdani system with min (AND), max (accumulation) and
``defuzzify_method='centroid'``; it is slow (milliseconds per evaluation) but the well-known
implementation. Only output sets that some rule concludes are added: scikit-fuzzy cannot
evaluate array inputs with an output set no rule uses, and such a set has no effect anyway.
"""

from __future__ import annotations

import functools
import operator
from typing import TYPE_CHECKING

from fuzzyh_batch.fuzzy.system import MamdaniSystem

if TYPE_CHECKING:
    from skfuzzy import control as ctrl


def skfuzzy_control_system(system: MamdaniSystem) -> ctrl.ControlSystem:
    """A ``skfuzzy.control.ControlSystem`` with the same universes, sets and rules."""
    from skfuzzy import control as ctrl  # on use: it imports matplotlib, seconds a process

    antecedents = []
    for var in system.inputs:
        a = ctrl.Antecedent(var.universe.copy(), var.name)
        for s in var.sets:
            a[s.name] = s.membership(a.universe)
        antecedents.append(a)
    out = system.output
    consequent = ctrl.Consequent(out.universe.copy(), out.name, defuzzify_method="centroid")
    used = {r.consequent for r in system.rules}
    for s in out.sets:
        if s.name in used:
            consequent[s.name] = s.membership(consequent.universe)
    rules = [
        ctrl.Rule(
            functools.reduce(operator.and_, [a[t] for a, t in zip(antecedents, r.antecedents)]),
            consequent[r.consequent],
            label=f"rule{i}",
        )
        for i, r in enumerate(system.rules)
    ]
    return ctrl.ControlSystem(rules)


def skfuzzy_simulation(system: MamdaniSystem) -> ctrl.ControlSystemSimulation:
    """A simulation of :func:`skfuzzy_control_system` (inputs clipped to the universes, as
    the fast engine does). Set inputs by variable name, scalars or arrays, then ``compute()``."""
    from skfuzzy import control as ctrl

    return ctrl.ControlSystemSimulation(skfuzzy_control_system(system), clip_to_bounds=True)
