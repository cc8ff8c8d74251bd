"""Homographies from rail marks on an exact pinhole view of a flat track."""

import numpy as np
import pytest
from calib_flat_track import FlatTrackCamera

from fuzzyh_batch.calibration import PAPER_RANGES, calibrate, fit_range, load_calibration, matrix_name

POSES = {
    "level": FlatTrackCamera(),
    "yawed-rolled-offset": FlatTrackCamera(yaw_deg=0.4, roll_deg=1.0, x0_m=0.3, camera_height_m=4.2),
    "steep": FlatTrackCamera(pitch_deg=1.6, focal_px=4500, camera_height_m=5.3),
}
MARKS_M = list(range(100, 951, 50))


@pytest.fixture(params=list(POSES), ids=list(POSES))
def camera(request):
    return POSES[request.param]


def true_foot_points(camera, n=400, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.uniform(100, 950, n)
    x = rng.uniform(-4, 4, n)  # on and beside the track
    return camera.ground(x, d), d


@pytest.mark.parametrize("method", ["ends", "lstsq"])
def test_single_homography_is_exact_on_a_flat_track(camera, method):
    """The issue's goal: error <= 0.5 % at every mark and every true foot point, 100..950 m."""
    marks = camera.marks(MARKS_M)
    cal = calibrate(marks, method=method)
    h = cal.full_range
    assert h.name == "H400-950"
    centres = np.array([[(k.left[0] + k.right[0]) / 2, (k.left[1] + k.right[1]) / 2] for k in marks.marks])
    at_marks = h.distance(centres)
    assert np.max(np.abs(at_marks - marks.distances) / marks.distances) <= 0.005
    uv, d = true_foot_points(camera)
    rel = np.abs(h.distance(uv) - d) / d
    assert rel.max() <= 0.005
    # In fact it is exact up to the solver's tolerance: the track is a plane.
    assert rel.max() < (1e-9 if method == "ends" else 1e-5)


def test_every_range_matrix_is_exact_and_ordered(camera):
    cal = calibrate(camera.marks(MARKS_M))
    assert list(cal.matrices) == ["H400-950", "H400-600", "H500-700", "H600-800", "H700-900", "H800-950"]
    assert [m.range_m for m in cal.range_matrices()] == [tuple(map(float, r)) for r in PAPER_RANGES]
    uv, d = true_foot_points(camera, 50)
    for m in cal.matrices.values():
        assert m.H[2, 2] == 1.0 and m.H_inv[2, 2] == pytest.approx(1.0)
        np.testing.assert_allclose(m.H_inv @ m.H / (m.H_inv @ m.H)[2, 2], np.eye(3), atol=1e-9)
        np.testing.assert_allclose(m.distance(uv), d, rtol=1e-7)
        assert m.marks_m == m.range_m


def test_rows_and_horizon_match_the_camera(camera):
    cal = calibrate(camera.marks(MARKS_M))
    m = cal.matrices["H600-800"]
    v_near, v_far = m.rows
    assert v_near == pytest.approx(camera.ground(0, 600)[0, 1], abs=1e-6)
    assert v_far == pytest.approx(camera.ground(0, 800)[0, 1], abs=1e-6)
    u = np.array([0.0, 320.0, 639.0])
    np.testing.assert_allclose(m.horizon_v(u), camera.horizon_v(u), atol=1e-3)


def test_lstsq_uses_every_mark_inside_the_range():
    cam = POSES["level"]
    cal = calibrate(cam.marks(MARKS_M), method="lstsq")
    assert cal.matrices["H400-600"].marks_m == (400, 450, 500, 550, 600)
    assert cal.matrices["H400-950"].method == "lstsq"


def test_lstsq_averages_noisy_marks_better_than_the_ends():
    """Marks clicked with 0.05 px noise: over 20 trials, least squares over every mark gives a
    smaller RMS distance error than the four end points."""
    cam = POSES["level"]
    rng = np.random.default_rng(3)
    clean = cam.marks(MARKS_M)
    uv, d = true_foot_points(cam, 300)
    inside = (d >= 400) & (d <= 950)
    err = {"ends": [], "lstsq": []}
    for _ in range(20):
        noisy = clean.model_copy(
            update={
                "marks": [
                    k.model_copy(update={"left": tuple(np.add(k.left, rng.normal(0, 0.05, 2))),
                                         "right": tuple(np.add(k.right, rng.normal(0, 0.05, 2)))})
                    for k in clean.marks
                ]
            }
        )
        for method in err:
            h = calibrate(noisy, method=method).full_range
            err[method].append(np.sqrt(np.mean((h.distance(uv[inside]) - d[inside]) ** 2)))
    assert np.mean(err["lstsq"]) < 0.7 * np.mean(err["ends"])


def test_defaults_follow_the_marks_when_the_paper_distances_are_missing():
    cam = POSES["level"]
    cal = calibrate(cam.marks([50, 120, 300]))
    assert list(cal.matrices) == ["H50-300"]
    assert cal.range_matrices() == []
    cal = calibrate(cam.marks([50, 120, 300]), consecutive=True)
    assert list(cal.matrices) == ["H50-300", "H50-120", "H120-300"]
    cal = calibrate(cam.marks([50, 120, 300]), full_range=(120, 300), ranges=[(50, 120)])
    assert cal.full_range_name == "H120-300" and [m.name for m in cal.range_matrices()] == ["H50-120"]


def test_save_and_load_round_trip(tmp_path, camera):
    cal = calibrate(camera.marks(MARKS_M), consecutive=True)
    path = tmp_path / "cal.yaml"
    cal.save(path)
    back = load_calibration(path)
    assert back.source == path
    assert list(back.matrices) == list(cal.matrices)
    assert back.image_size == (640, 480) and back.gauge_m == 1.435 and back.full_range_name == "H400-950"
    assert back.marks == cal.marks
    uv, d = true_foot_points(camera, 30)
    for name, m in cal.matrices.items():
        np.testing.assert_allclose(back.matrices[name].H, m.H, rtol=1e-12)
        np.testing.assert_allclose(back.matrices[name].distance(uv), m.distance(uv), rtol=1e-10)


def test_focal_length_from_marks():
    cam = POSES["level"]
    assert calibrate(cam.marks(MARKS_M)).focal_px() == pytest.approx(cam.focal_px, rel=1e-3)


def test_matrix_names():
    assert matrix_name(400.0, 950.0) == "H400-950"
    assert matrix_name(412.5, 600) == "H412.5-600"
    assert fit_range(POSES["level"].marks([400, 450]), 400, 450).name == "H400-450"
