"""The non-fuzzy estimators on the synth helper's scenarios (exact boxes of people standing on
the track, the scenario's own rail marks as calibration)."""

import numpy as np
import pytest
from calib_flat_track import build_estimator

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.types import Detections


def standing(renderer, d, lateral=0.0, height_m=1.75):
    x = np.full_like(d, lateral)
    foot = renderer.project(np.c_[x, d, np.zeros_like(d)])
    head = renderer.project(np.c_[x, d, np.full_like(d, height_m)])
    return Detections(np.c_[foot[:, 0] - 2, head[:, 1], foot[:, 0] + 2, foot[:, 1]], label=["person"] * len(d))


@pytest.fixture(scope="module")
def hilly(tmp_path_factory):
    r = Renderer(load_scenario("hilly"))
    path = tmp_path_factory.mktemp("hilly") / "cal.yaml"
    calibrate(r.marks()).save(path)
    return r, path


def max_error(renderer, path, d, name, **params):
    est = build_estimator(name, calibration=path, **params)
    return np.max(np.abs(est.estimate(None, standing(renderer, d), renderer.rails()).metres - d))


def test_range_matrices_follow_a_hilly_track(hilly):
    r, path = hilly
    d = np.arange(400.0, 951.0, 10.0)
    single = max_error(r, path, d, "homography")
    ranged = max_error(r, path, d, "multi-homography")
    dense = max_error(r, path, d, "multi-homography", ranges="consecutive")
    assert single > 50  # one plane cannot follow the hills ...
    assert ranged < 0.6 * single  # ... five ranges do better ...
    assert dense < 0.05  # ... and a matrix per 50 m of marks follows the track
    # On a hill every estimate is still a finite positive distance.
    est = build_estimator("homography", calibration=path).estimate(None, standing(r, d), None)
    assert np.isfinite(est.metres).all() and (est.metres > 0).all()


def test_baselines_with_exact_boxes_and_rails(hilly):
    r, path = hilly
    d = np.arange(400.0, 951.0, 50.0)
    assert max_error(r, path, d, "rail-gauge") / 950 < 0.01
    assert max_error(r, path, d, "pinhole-height") / 950 < 0.01
