"""Where a matrix gives no distance: at or above the horizon, or behind the camera."""

import numpy as np
import pytest
from calib_flat_track import FlatTrackCamera

from fuzzyh_batch.calibration import calibrate


@pytest.fixture
def cam():
    return FlatTrackCamera(roll_deg=2.0)


def test_above_and_at_the_horizon_is_nan(cam):
    h = calibrate(cam.marks([400, 600, 950])).full_range
    u = np.array([10.0, 320.0, 600.0])
    hv = cam.horizon_v(u)
    uv = np.concatenate([np.c_[u, hv - 5], np.c_[u, h.horizon_v(u)], np.c_[u, hv + 1e-3], [[320, 0]]])
    d = h.distance(uv)
    assert np.isnan(d[:6]).all()
    assert np.isnan(d[-1])
    # Just below the horizon the distance is huge but finite and positive.
    assert (d[6:9] > 1e5).all() and np.isfinite(d[6:9]).all()


def test_horizon_offset_sign(cam):
    h = calibrate(cam.marks([400, 950])).full_range
    below = cam.ground([0, 1, -2], [100, 500, 900])
    assert (h.horizon_offset(below) > 0).all()
    assert (h.horizon_offset(below - [0, 200]) < 0).all()


def test_points_behind_the_distance_origin_are_nan():
    """Marks measured from a point 150 m ahead of the camera: the track nearer than that point
    maps to y <= 0, which is behind the origin of the distances: NaN, never a negative number."""
    cam = FlatTrackCamera()
    marks = cam.marks([400, 600, 950])
    shifted = marks.model_copy(update={"marks": [k.model_copy(update={"distance_m": k.distance_m - 150}) for k in marks.marks]})
    h = calibrate(shifted, full_range=(250, 800)).full_range
    d = h.distance(cam.ground([0, 0, 0], [100, 149.0, 300]))
    assert np.isnan(d[:2]).all()
    assert d[2] == pytest.approx(150, rel=1e-7)


def test_empty_input_gives_empty_output(cam):
    h = calibrate(cam.marks([400, 950])).full_range
    assert h.distance(np.zeros((0, 2))).shape == (0,)


def test_matrix_set_equals_each_matrix_alone(cam):
    from fuzzyh_batch.calibration import MatrixSet

    cal = calibrate(cam.marks([400, 500, 600, 700, 800, 900, 950]))
    mats = list(cal.matrices.values())
    rng = np.random.default_rng(1)
    uv = np.c_[rng.uniform(0, 640, 300), rng.uniform(0, 480, 300)]  # many above the horizon
    which = rng.integers(0, len(mats), 300)
    got = MatrixSet(mats).world(which, uv)
    want = np.stack([mats[k].world(uv[i : i + 1])[0] for i, k in enumerate(which)])
    np.testing.assert_allclose(got, want, rtol=1e-12, equal_nan=True)
    assert np.isnan(got[:, 1]).any() and np.isfinite(got[:, 1]).any()
