"""What a Mamdani fuzzy system is: variables on discrete universes, their sets, and the rules.

Plain frozen dataclasses, validated when built, shared by the fast engine
(:mod:`fuzzyh_batch.fuzzy.engine`) and the scikit-fuzzy reference
(:mod:`fuzzyh_batch.fuzzy.reference`), so both evaluate exactly the same system.

Membership functions are scikit-fuzzy's ``trimf`` (points a <= b <= c) and ``trapmf``
(a <= b <= c <= d), sampled on the variable's universe. Between universe points a membership is
the linear interpolation of those samples, as in scikit-fuzzy; :meth:`FuzzyVariable.on_grid`
puts every breakpoint on the universe, so the sampled sets are the exact triangles and
trapezoids.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from fuzzyh_batch.errors import FuzzyhError

SHAPES: dict[str, int] = {"trimf": 3, "trapmf": 4}


class FuzzySystemError(FuzzyhError, ValueError):
    """A fuzzy system is inconsistent: a bad set, an unknown set in a rule, inputs no rule covers."""


@dataclass(frozen=True)
class FuzzySet:
    """One linguistic term: ``shape`` 'trimf' (3 points) or 'trapmf' (4 points), in the
    variable's unit."""

    name: str
    shape: str
    points: tuple[float, ...]

    def __post_init__(self):
        if self.shape not in SHAPES:
            raise FuzzySystemError(f"set {self.name!r}: shape must be one of {', '.join(SHAPES)}, got {self.shape!r}")
        pts = tuple(float(p) for p in self.points)
        if len(pts) != SHAPES[self.shape]:
            raise FuzzySystemError(f"set {self.name!r}: {self.shape} needs {SHAPES[self.shape]} points, got {len(pts)}")
        if not all(np.isfinite(pts)) or any(b < a for a, b in itertools.pairwise(pts)):
            raise FuzzySystemError(f"set {self.name!r}: points must be finite and non-decreasing, got {list(pts)}")
        object.__setattr__(self, "points", pts)

    def membership(self, universe: np.ndarray) -> np.ndarray:
        """The set sampled on a universe, by scikit-fuzzy's own function."""
        import skfuzzy  # on use: importing it (scipy and more) costs every process start a second

        fn = skfuzzy.trimf if self.shape == "trimf" else skfuzzy.trapmf
        return np.asarray(fn(universe, list(self.points)), dtype=np.float64)


@dataclass(frozen=True)
class FuzzyVariable:
    """An input or output variable: a sorted 1-D universe and its sets (in order)."""

    name: str
    universe: np.ndarray
    sets: tuple[FuzzySet, ...]

    def __post_init__(self):
        u = np.asarray(self.universe, dtype=np.float64).reshape(-1)
        if len(u) < 2 or not np.all(np.isfinite(u)) or np.any(np.diff(u) <= 0):
            raise FuzzySystemError(f"variable {self.name!r}: the universe must be 2+ strictly increasing finite values")
        u.setflags(write=False)
        object.__setattr__(self, "universe", u)
        sets = tuple(self.sets)
        names = [s.name for s in sets]
        if not sets:
            raise FuzzySystemError(f"variable {self.name!r} has no sets")
        if len(set(names)) != len(names):
            raise FuzzySystemError(f"variable {self.name!r}: set names repeat: {names}")
        object.__setattr__(self, "sets", sets)
        for s in sets:
            if not np.any(s.membership(u) > 0):
                raise FuzzySystemError(
                    f"variable {self.name!r}: set {s.name!r} {list(s.points)} is zero on the whole universe "
                    f"[{u[0]:g}, {u[-1]:g}]"
                )

    @classmethod
    def on_grid(cls, name: str, low: float, high: float, step: float, sets: Sequence[FuzzySet]) -> "FuzzyVariable":
        """A universe of evenly spaced points from ``low`` to ``high`` (about ``step`` apart),
        plus every set breakpoint that lies inside, so the sampled sets are exact."""
        if not (np.isfinite(low) and np.isfinite(high) and high > low):
            raise FuzzySystemError(f"variable {name!r}: universe needs low < high, got [{low:g}, {high:g}]")
        if not step > 0:
            raise FuzzySystemError(f"variable {name!r}: resolution must be > 0, got {step:g}")
        grid = np.linspace(low, high, int(round((high - low) / step)) + 1)
        inside = [p for s in sets for p in s.points if low < p < high]
        return cls(name, np.union1d(grid, inside), tuple(sets))

    @property
    def set_names(self) -> list[str]:
        return [s.name for s in self.sets]

    def index(self, set_name: str) -> int:
        try:
            return self.set_names.index(set_name)
        except ValueError:
            raise FuzzySystemError(
                f"variable {self.name!r} has no set {set_name!r}; its sets: {', '.join(self.set_names)}"
            ) from None

    def memberships(self) -> np.ndarray:
        """(S, U): every set sampled on the universe."""
        return np.stack([s.membership(self.universe) for s in self.sets])


@dataclass(frozen=True)
class FuzzyRule:
    """IF input_1 is antecedents[0] AND input_2 is antecedents[1] ... THEN output is consequent."""

    antecedents: tuple[str, ...]
    consequent: str

    def __str__(self) -> str:
        return f"{' & '.join(self.antecedents)} -> {self.consequent}"


@dataclass(frozen=True)
class MamdaniSystem:
    """Inputs, one output and AND-rules; inference is min (AND), max (aggregation) and the
    centroid of the aggregated output set."""

    inputs: tuple[FuzzyVariable, ...]
    output: FuzzyVariable
    rules: tuple[FuzzyRule, ...]

    def __post_init__(self):
        object.__setattr__(self, "inputs", tuple(self.inputs))
        object.__setattr__(self, "rules", tuple(self.rules))
        names = [v.name for v in self.inputs] + [self.output.name]
        if len(set(names)) != len(names):
            raise FuzzySystemError(f"variable names repeat: {names}")
        if not self.rules:
            raise FuzzySystemError("the system has no rules")
        for rule in self.rules:
            if len(rule.antecedents) != len(self.inputs):
                raise FuzzySystemError(
                    f"rule {rule}: needs one set per input ({', '.join(v.name for v in self.inputs)})"
                )
            for var, term in zip(self.inputs, rule.antecedents):
                var.index(term)
            self.output.index(rule.consequent)

    def rule_indices(self) -> tuple[np.ndarray, np.ndarray]:
        """(R, n_inputs) antecedent set indices and (R,) consequent set indices."""
        ante = np.array([[v.index(t) for v, t in zip(self.inputs, r.antecedents)] for r in self.rules], dtype=np.intp)
        cons = np.array([self.output.index(r.consequent) for r in self.rules], dtype=np.intp)
        return ante, cons

    def uncovered_inputs(self) -> tuple[float, ...] | None:
        """Input values (inside the universes) where no rule fires, or None if every input
        combination fires at least one rule.

        Exact, not sampled at random: memberships are linear between universe points, so on
        each open interval between two universe points a set is either zero throughout or
        positive throughout. The universe points and the interval midpoints therefore show
        every pattern of "which sets are positive"; every combination of those patterns
        across the inputs must fire some rule.
        """
        patterns = []
        for var in self.inputs:
            u = var.universe
            samples = np.concatenate([u, 0.5 * (u[:-1] + u[1:])])
            positive = np.stack([np.interp(samples, u, m) > 0 for m in var.memberships()], axis=1)
            uniq, first = np.unique(positive, axis=0, return_index=True)
            patterns.append([(row, samples[i]) for row, i in zip(uniq, first)])
        ante, _ = self.rule_indices()
        for combo in itertools.product(*patterns):
            fires = np.ones(len(ante), dtype=bool)
            for k, (row, _) in enumerate(combo):
                fires &= row[ante[:, k]]
            if not fires.any():
                return tuple(float(value) for _, value in combo)
        return None

    def require_coverage(self) -> None:
        """Raise unless some rule fires for every input combination inside the universes."""
        gap = self.uncovered_inputs()
        if gap is not None:
            where = ", ".join(f"{v.name}={x:g}" for v, x in zip(self.inputs, gap))
            raise FuzzySystemError(f"no rule fires at {where}: add a rule for the sets that cover it")
