"""The vectorised Mamdani engine against scikit-fuzzy's ControlSystemSimulation (the reference)."""

import numpy as np
import pytest
import skfuzzy
from calib_flat_track import FlatTrackCamera

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.estimators.fuzzyh import FuzzyhParams, build_system
from fuzzyh_batch.fuzzy import (
    FuzzyRule,
    FuzzySet,
    FuzzySystemError,
    FuzzyVariable,
    MamdaniEngine,
    MamdaniSystem,
    skfuzzy_simulation,
)

# scikit-fuzzy 0.5 calls np.maximum with a positional out argument (deprecated in numpy 2).
pytestmark = pytest.mark.filterwarnings("ignore:Passing more than 2 positional arguments:DeprecationWarning")


@pytest.fixture(scope="module")
def default_system(tmp_path_factory):
    """The fuzzyh default system for a calibrated flat track (rolled, yawed camera)."""
    cam = FlatTrackCamera(roll_deg=0.4, yaw_deg=0.2)
    cal = calibrate(cam.marks(range(400, 951, 50)))
    path = tmp_path_factory.mktemp("cal") / "cal.yaml"
    cal.save(path)
    params = FuzzyhParams.model_validate({"calibration": path})
    return build_system(params, cal, cal.range_matrices(), cal.full_range)


def modified_system() -> MamdaniSystem:
    """Unlike the default: other universes and resolutions, a Kd universe that misses the set
    breakpoints (sampled peaks below 1, flat tops), a set reaching past its universe, uneven
    sets, only 11 rules, one output set no rule uses."""
    S = FuzzySet
    a = FuzzyVariable.on_grid(
        "a",
        0.0,
        10.0,
        0.25,
        [S("lo", "trapmf", (-2.0, 0.0, 2.0, 5.0)), S("mid", "trimf", (1.0, 4.0, 8.5)), S("hi", "trapmf", (4.5, 9.0, 10.0, 10.0))],
    )
    b = FuzzyVariable.on_grid(
        "b", -1.0, 1.0, 0.05, [S("neg", "trimf", (-1.0, -1.0, 0.2)), S("zero", "trimf", (-0.6, 0.0, 0.7)), S("pos", "trapmf", (-0.1, 0.6, 1.0, 1.0))]
    )
    out = FuzzyVariable(
        "out",
        np.linspace(0.0, 1.0, 37),  # breakpoints not on the universe: interpolated sets, as skfuzzy has them
        (
            S("s1", "trapmf", (0.0, 0.0, 0.13, 0.37)),
            S("s2", "trimf", (0.2, 0.41, 0.66)),
            S("s3", "trapmf", (0.45, 0.55, 0.62, 0.8)),
            S("s4", "trimf", (0.6, 0.93, 1.0)),
            S("unused", "trimf", (0.0, 0.5, 1.0)),
        ),
    )
    rules = [
        (("lo", "neg"), "s1"),
        (("lo", "zero"), "s2"),
        (("lo", "pos"), "s2"),
        (("mid", "neg"), "s2"),
        (("mid", "zero"), "s3"),
        (("mid", "pos"), "s4"),
        (("hi", "neg"), "s3"),
        (("hi", "zero"), "s4"),
        (("hi", "pos"), "s4"),
        (("mid", "pos"), "s1"),  # two rules on one antecedent pair, different conclusions
        (("hi", "zero"), "s1"),
    ]
    return MamdaniSystem((a, b), out, tuple(FuzzyRule(x, y) for x, y in rules))


def random_inputs(system: MamdaniSystem, n: int, seed: int = 7):
    """Uniform over each universe widened by 10 % on both sides (clipping is tested too)."""
    rng = np.random.default_rng(seed)
    cols = []
    for var in system.inputs:
        lo, hi = var.universe[0], var.universe[-1]
        pad = 0.1 * (hi - lo)
        cols.append(rng.uniform(lo - pad, hi + pad, n))
    return cols


def reference(system: MamdaniSystem, inputs) -> np.ndarray:
    sim = skfuzzy_simulation(system)
    for var, x in zip(system.inputs, inputs):
        sim.input[var.name] = x
    sim.compute()
    return np.asarray(sim.output[system.output.name])


def assert_equals_skfuzzy(system, n):
    inputs = random_inputs(system, n)
    ours = MamdaniEngine(system).evaluate(*inputs)
    ref = reference(system, inputs)
    assert ours.shape == ref.shape == (n,)
    assert np.all(np.isfinite(ours))
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-6)
    return ours


def test_default_system_equals_skfuzzy(default_system):
    out = assert_equals_skfuzzy(default_system, 1000)
    assert 0.0 < out.min() and out.max() < 1.0


def test_modified_system_equals_skfuzzy():
    assert_equals_skfuzzy(modified_system(), 1000)


@pytest.mark.e2e
def test_ten_thousand_pairs_equal_skfuzzy(default_system):
    """The issue's figure: 10 000 random pairs, both systems, within 1e-6."""
    assert_equals_skfuzzy(default_system, 10_000)
    assert_equals_skfuzzy(modified_system(), 10_000)


def test_single_values_equal_skfuzzy_scalar_simulation(default_system):
    """scikit-fuzzy's scalar path (its own universe upsampling) agrees too, including at the
    universe ends, at set breakpoints and outside the universes."""
    dh_u, v_u = (var.universe for var in default_system.inputs)
    breaks = [p for s in default_system.inputs[0].sets for p in s.points]
    pairs = [(dh_u[0], v_u[0]), (dh_u[-1], v_u[-1]), (-50.0, 1e4), (breaks[3], 150.0), (700.0, 171.3)]
    engine = MamdaniEngine(default_system)
    sim = skfuzzy_simulation(default_system)
    for dh, v in pairs:
        sim.input["dh"] = dh
        sim.input["v"] = v
        sim.compute()
        assert engine.evaluate(dh, v) == pytest.approx(sim.output["kd"], abs=1e-9)


def test_shape_and_clipping(default_system):
    engine = MamdaniEngine(default_system)
    grid = engine.evaluate(np.full((2, 3), 650.0), np.full((2, 3), 160.0))
    assert grid.shape == (2, 3) and np.ptp(grid) == 0
    lo, hi = default_system.inputs[0].universe[[0, -1]]
    assert engine.evaluate(lo - 500.0, 160.0) == engine.evaluate(lo, 160.0)
    assert engine.evaluate(hi + 1e6, 160.0) == engine.evaluate(hi, 160.0)


def test_one_rule_firing_gives_that_sets_centroid():
    """Where a single rule fires fully, the output is the centroid of its (uncut) set."""
    S = FuzzySet
    x = FuzzyVariable.on_grid("x", 0.0, 1.0, 0.1, [S("all", "trapmf", (0.0, 0.0, 1.0, 1.0))])
    y = FuzzyVariable.on_grid("y", 0.0, 10.0, 0.5, [S("tri", "trimf", (2.0, 3.0, 8.0))])
    system = MamdaniSystem((x,), y, (FuzzyRule(("all",), "tri"),))
    assert MamdaniEngine(system).evaluate(0.5) == pytest.approx((2.0 + 3.0 + 8.0) / 3.0, abs=1e-12)


def test_uncovered_inputs_are_found_and_give_nan():
    """Without a rule for (hi, pos) the system is rejected by require_coverage, which names
    a point where nothing fires; the engine returns NaN there (scikit-fuzzy raises)."""
    base = modified_system()
    rules = tuple(r for r in base.rules if r.antecedents not in (("hi", "pos"), ("mid", "pos")))
    system = MamdaniSystem(base.inputs, base.output, rules)
    gap = system.uncovered_inputs()
    assert gap is not None
    a, b = gap
    assert a >= 8.5 and b >= 0.7  # only 'hi' and only 'pos' are non-zero there
    with pytest.raises(FuzzySystemError, match="no rule fires at a="):
        system.require_coverage()
    assert np.isnan(MamdaniEngine(system).evaluate(a, b))
    assert np.isfinite(MamdaniEngine(system).evaluate(2.0, 0.0))
    assert base.uncovered_inputs() is None


def test_sets_are_skfuzzys_functions():
    u = np.linspace(0.0, 10.0, 41)
    np.testing.assert_array_equal(FuzzySet("t", "trimf", (1, 4, 8)).membership(u), skfuzzy.trimf(u, [1, 4, 8]))
    np.testing.assert_array_equal(FuzzySet("z", "trapmf", (0, 2, 3, 9)).membership(u), skfuzzy.trapmf(u, [0, 2, 3, 9]))


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: FuzzySet("t", "gaussmf", (1, 2)), "shape must be one of"),
        (lambda: FuzzySet("t", "trimf", (1, 2)), "needs 3 points"),
        (lambda: FuzzySet("t", "trimf", (3, 2, 4)), "non-decreasing"),
        (lambda: FuzzyVariable.on_grid("x", 0, 1, 0.1, [FuzzySet("far", "trimf", (2, 3, 4))]), "zero on the whole universe"),
        (lambda: FuzzyVariable.on_grid("x", 1, 0, 0.1, [FuzzySet("t", "trimf", (0, 1, 2))]), "low < high"),
        (
            lambda: MamdaniSystem(modified_system().inputs, modified_system().output, (FuzzyRule(("lo", "nope"), "s1"),)),
            "has no set 'nope'",
        ),
        (lambda: MamdaniSystem(modified_system().inputs, modified_system().output, (FuzzyRule(("lo",), "s1"),)), "one set per input"),
    ],
)
def test_inconsistent_systems_are_clear_errors(make, message):
    with pytest.raises(FuzzySystemError, match=message):
        make()
