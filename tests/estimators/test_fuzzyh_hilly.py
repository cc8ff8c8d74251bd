"""Acceptance: on the `hilly` scenario (level to 600 m, then +1.8 %) FuzzyH beats the single
homography: max error <= 0.6 x, and never worse in any 50 m band from 400 to 950 m."""

import numpy as np
import pytest
from calib_flat_track import build_estimator

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.types import Detections, Frame

pytestmark = pytest.mark.e2e


@pytest.fixture(scope="module")
def hilly(tmp_path_factory):
    renderer = Renderer(load_scenario("hilly"))
    path = tmp_path_factory.mktemp("hilly") / "calibration.yaml"
    calibrate(renderer.marks()).save(path)
    return renderer, build_estimator("fuzzyh", calibration=path), build_estimator("homography", calibration=path)


def boxes_at(foot: np.ndarray) -> Detections:
    """Person-like boxes whose bottom centre is the given foot point."""
    u, v = foot[:, 0], foot[:, 1]
    return Detections(np.c_[u - 2.0, v - 14.0, u + 2.0, v], label=["person"] * len(foot))


def errors(renderer, estimators, distances, lateral):
    xyz = np.c_[np.broadcast_to(lateral, distances.shape), distances, np.zeros_like(distances)]
    foot = renderer.project(xyz)
    frame = Frame("hilly", 0, 0, np.zeros((480, 640), np.uint8))
    return [np.abs(e.estimate(frame, boxes_at(foot), None).metres - distances) for e in estimators]


@pytest.mark.parametrize("lateral", [0.0, 0.7, -0.7])
def test_fuzzyh_beats_the_single_homography_on_true_foot_points(hilly, lateral):
    renderer, fuzzyh, single = hilly
    d = np.arange(400.0, 950.0 + 1e-9, 2.0)
    e_fuzzy, e_single = errors(renderer, (fuzzyh, single), d, lateral)
    assert np.isfinite(e_fuzzy).all()
    assert e_single.max() > 100.0  # the scenario really defeats one plane (132 m at 610 m)
    assert e_fuzzy.max() <= 0.6 * e_single.max()
    for start in np.arange(400.0, 950.0, 50.0):
        band = (d >= start) & (d <= start + 50.0)
        assert e_fuzzy[band].max() <= e_single[band].max(), f"band {start:g}-{start + 50:g} m"


def test_fuzzyh_beats_the_single_homography_on_the_scenarios_people(hilly):
    """The rendered people (truth foot points of the vibrating camera, every 10th frame)."""
    renderer, fuzzyh, single = hilly
    truth = [o for i in range(0, renderer.frame_count, 10) for o in renderer.truth(i)]
    d = np.array([o.distance_m for o in truth])
    foot = np.array([o.foot for o in truth])
    assert d.min() < 450 and d.max() > 900
    frame = Frame("hilly", 0, 0, np.zeros((480, 640), np.uint8))
    e_fuzzy, e_single = (np.abs(e.estimate(frame, boxes_at(foot), None).metres - d) for e in (fuzzyh, single))
    assert e_fuzzy.max() <= 0.6 * e_single.max()
    for start in np.arange(400.0, 950.0, 50.0):
        band = (d >= start) & (d < start + 50.0)
        if band.any():
            assert e_fuzzy[band].max() <= e_single[band].max(), f"band {start:g}-{start + 50:g} m"
