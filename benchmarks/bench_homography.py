"""Accuracy and speed of the calibrated non-fuzzy estimators on the synthetic scenarios.

For each scenario: calibrate from its rail marks (default matrices), then estimate the distance
of people standing on the track centre line every 10 m from 400 to 950 m (exact boxes from the
scenario's projection) with every estimator, and print the largest absolute and relative error.
Then time each estimator's ``estimate`` on one frame of 64 detections and of 1 detection
(best of 7 repeats). Last line: ``homography_us_per_estimate=<a> multi_homography_us_per_estimate=<b>``.

    /work/venv/bin/python benchmarks/bench_homography.py
"""

from __future__ import annotations

import tempfile
import timeit
from pathlib import Path

import numpy as np

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.types import Detections

ESTIMATORS = [
    ("homography", {}),
    ("multi-homography", {}),
    ("multi-homography", {"ranges": "consecutive"}),
    ("pinhole-height", {}),
    ("rail-gauge", {}),
]


def build(name, **params):
    spec = get_registry().get("estimator", name)
    return spec.build(spec.params.model_validate(params))


def people(renderer, distances, lateral):
    foot = renderer.project(np.c_[lateral, distances, np.zeros_like(distances)])
    head = renderer.project(np.c_[lateral, distances, np.full_like(distances, 1.75)])
    return Detections(np.c_[foot[:, 0] - 2, head[:, 1], foot[:, 0] + 2, foot[:, 1]], label=["person"] * len(distances))


def best_time(fn, number=500, repeat=7) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number


def main() -> None:
    tmp = Path(tempfile.mkdtemp())
    print(f"{'scenario':14s} {'estimator':30s} {'max_abs_m':>10s} {'max_rel_%':>10s}")
    for scenario in ("paper-site", "hilly"):
        r = Renderer(load_scenario(scenario))
        path = tmp / f"{scenario}.yaml"
        calibrate(r.marks()).save(path)
        d = np.arange(400.0, 951.0, 10.0)
        dets = people(r, d, np.zeros_like(d))
        for name, params in ESTIMATORS:
            est = build(name, calibration=path, **params).estimate(None, dets, r.rails())
            err = np.abs(est.metres - d)
            label = name + (f"/{params['ranges']}" if params else "")
            print(f"{scenario:14s} {label:30s} {np.nanmax(err):10.2f} {100 * np.nanmax(err / d):10.2f}")
    r = Renderer(load_scenario("paper-site"))
    path = tmp / "paper-site.yaml"
    rng = np.random.default_rng(0)
    d = rng.uniform(400, 950, 64)
    many = people(r, d, rng.uniform(-2, 2, 64))
    one = many[np.arange(1)]
    rails = r.rails()
    print()
    print(f"{'estimator':30s} {'us/frame(64)':>13s} {'us/estimate':>12s} {'us/call(1)':>11s}")
    per = {}
    for name, params in ESTIMATORS:
        est = build(name, calibration=path, **params)
        t64 = best_time(lambda: est.estimate(None, many, rails))
        t1 = best_time(lambda: est.estimate(None, one, rails))
        label = name + (f"/{params['ranges']}" if params else "")
        per.setdefault(name, t64 / 64)
        print(f"{label:30s} {t64 * 1e6:13.1f} {t64 * 1e6 / 64:12.2f} {t1 * 1e6:11.1f}")
    print(f"homography_us_per_estimate={per['homography'] * 1e6:.2f} "
          f"multi_homography_us_per_estimate={per['multi-homography'] * 1e6:.2f}")


if __name__ == "__main__":
    main()
