"""Accuracy of every estimator, as the paper's Table 2, and the speed of FuzzyH.

    /work/venv/bin/python benchmarks/bench_estimators.py

For the ``paper-site`` and ``hilly`` scenarios: calibrate from the scenario's rail marks
(default matrices: H400-950 and the paper's five ranges), put a 1.75 m person on the track
centre line every 50 m from 400 to 950 m (exact boxes from the scenario's projection, the rails
of the undisturbed camera), and print for each true distance every estimator's estimate, its
absolute error (m) and relative error (%); then each estimator's largest errors over a 10 m grid.
The same for ``curved`` (marked 50-600 m: the full-range matrix H50-600 and a range matrix for
every 50 m of marks, as eval_tracking.py calibrates it; its H400-950 column is H50-600), a
person every 50 m from 100 to 600 m.

Then the speed of ``fuzzyh`` (hilly calibration, best of many repeats: other processes on a
shared machine only ever add time):
- a: ``estimate`` on one frame of 64 detections, divided by 64;
- b: ``estimate`` on one frame of 1 detection;
- c: scikit-fuzzy's ``ControlSystemSimulation`` of the same Mamdani system, one (dh, v) pair
  per ``compute()`` (the fuzzy inference alone, the rest of FuzzyH not included).
Last line: ``fuzzyh_us_per_estimate=<a> single_call_us=<b> skfuzzy_us_per_estimate=<c>``.
"""

from __future__ import annotations

import tempfile
import time
import timeit
import warnings
from pathlib import Path

import numpy as np
from bench_homography import build, people

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.fuzzy import skfuzzy_simulation
from fuzzyh_batch.synth import Renderer, load_scenario

ESTIMATORS = ("homography", "multi-homography", "fuzzyh", "pinhole-height", "rail-gauge")
SHORT = {"homography": "H400-950", "multi-homography": "multi-H", "fuzzyh": "FuzzyH", "pinhole-height": "pinhole", "rail-gauge": "gauge"}


def table(scenario: str, tmp: Path, near: float = 400.0, far: float = 950.0, consecutive: bool = False):
    r = Renderer(load_scenario(scenario))
    path = tmp / f"{scenario}.yaml"
    calibrate(r.marks(), consecutive=consecutive).save(path)
    estimators = {name: build(name, calibration=path) for name in ESTIMATORS}
    rails = r.rails()

    def run(d):
        dets = people(r, d, np.zeros_like(d))
        return {name: est.estimate(None, dets, rails).metres for name, est in estimators.items()}

    d = np.arange(near, far + 1.0, 50.0)
    got = run(d)
    print(f"\n{scenario}: estimate (m) / absolute error (m) / relative error (%)")
    print(f"{'true_m':>7s} " + " ".join(f"{SHORT[n]:>22s}" for n in ESTIMATORS))
    for i, true in enumerate(d):
        cells = []
        for name in ESTIMATORS:
            m = got[name][i]
            cells.append(f"{m:8.1f} {abs(m - true):6.1f} {100 * abs(m - true) / true:5.1f}%")
        print(f"{true:7.0f} " + " ".join(f"{c:>22s}" for c in cells))
    fine = np.arange(near, far + 1.0, 10.0)
    got = run(fine)
    print(f"{'max':>7s} " + " ".join(
        f"{np.nanmax(np.abs(got[n] - fine)):15.1f} {100 * np.nanmax(np.abs(got[n] - fine) / fine):5.1f}%" for n in ESTIMATORS
    ) + "   (every 10 m)")
    return r, path


def best_time(fn, number: int, repeat: int) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number


def main() -> None:
    tmp = Path(tempfile.mkdtemp())
    table("paper-site", tmp)
    r, path = table("hilly", tmp)
    table("curved", tmp, 100.0, 600.0, consecutive=True)

    fuzzyh = build("fuzzyh", calibration=path)
    rng = np.random.default_rng(0)
    d = rng.uniform(400, 950, 64)
    many = people(r, d, rng.uniform(-2, 2, 64))
    one = many[np.arange(1)]
    # Many short windows: the fastest is the one no other process interrupted.
    a = best_time(lambda: fuzzyh.estimate(None, many, None), number=20, repeat=1000) / 64
    b = best_time(lambda: fuzzyh.estimate(None, one, None), number=20, repeat=2000)

    sim = skfuzzy_simulation(fuzzyh.system)
    q = fuzzyh.project(many.foot_points)
    dh = q[:, fuzzyh.blend.col_dh] / q[:, fuzzyh.blend.col_dh + 1]
    v = many.foot_points[:, 1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # skfuzzy 0.5 on numpy 2
        times = []
        for x, y in zip(dh, v):
            start = time.perf_counter()
            sim.input["dh"] = x
            sim.input["v"] = y
            sim.compute()
            sim.output["kd"]
            times.append(time.perf_counter() - start)
    c = float(np.median(times))
    print(f"\nfuzzyh: {a * 1e6:.2f} us per estimate in frames of 64, {b * 1e6:.1f} us per call of 1 detection; "
          f"skfuzzy ControlSystemSimulation {c * 1e6:.0f} us per (dh, v) (median of 64)")
    print(f"fuzzyh_us_per_estimate={a * 1e6:.2f} single_call_us={b * 1e6:.1f} skfuzzy_us_per_estimate={c * 1e6:.0f}")


if __name__ == "__main__":
    main()
