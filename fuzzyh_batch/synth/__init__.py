"""Scenario generator: synthetic thermal railway footage with exact ground truth.

::

    from fuzzyh_batch.synth import load_scenario, Renderer
    r = Renderer(load_scenario("paper-site"))
    frame, truth, rails = r.frame(0), r.truth(0), r.rails(0)
"""

from fuzzyh_batch.synth.render import Renderer, TruthObject
from fuzzyh_batch.synth.scenario import Scenario, ScenarioError, load_scenario, shipped_scenarios

__all__ = ["Renderer", "TruthObject", "Scenario", "ScenarioError", "load_scenario", "shipped_scenarios"]
