"""Calibration on a curve: the centre line fitted with the ground plane, distances along it."""

import numpy as np
import pytest
import yaml
from calib_flat_track import CurvedTrackCamera, FlatTrackCamera

from fuzzyh_batch.calibration import calibrate, load_calibration
from fuzzyh_batch.calibration.centreline import CURVE_TEST_PX, Centreline, centre_departure_px, looks_curved
from fuzzyh_batch.errors import CalibrationError

CURVE = CurvedTrackCamera()  # straight to 100 m, then R 2000 m to the right
MARKS = CURVE.marks(range(50, 601, 50))
STRAIGHT = FlatTrackCamera(roll_deg=0.5, yaw_deg=0.2)
STRAIGHT_MARKS = STRAIGHT.marks(range(400, 951, 50))
# track points between and beyond the marks, on and beside the centre line
LATERAL = np.array([0.0, -2.0, 1.5, 0.0, 3.0, 0.0, -1.0, 0.0])
CHAINAGE = np.array([75.0, 125.0, 333.0, 475.0, 575.0, 640.0, 700.0, 820.0])


@pytest.fixture(scope="module")
def curved():
    return calibrate(MARKS, consecutive=True)


def test_the_auto_test_tells_a_curve_from_a_straight_track():
    assert centre_departure_px(MARKS) > 50 * CURVE_TEST_PX and looks_curved(MARKS)
    assert centre_departure_px(STRAIGHT_MARKS) < 1e-3 and not looks_curved(STRAIGHT_MARKS)
    two = MARKS.model_copy(update={"marks": MARKS.marks[:2]})  # two points always lie on a line
    assert np.isnan(centre_departure_px(two)) and not looks_curved(two)


def test_the_centre_line_and_the_distances_along_it_are_recovered(curved):
    line = curved.centreline
    assert line.start_m == pytest.approx(100.0, abs=1e-6) and line.radius_m == pytest.approx(2000.0, rel=1e-9)
    assert line.rms_px < 1e-6
    uv = CURVE.ground(LATERAL, CHAINAGE)
    for m in curved.matrices.values():  # every matrix maps the true ground plane
        np.testing.assert_allclose(m.world(uv), np.c_[LATERAL, CHAINAGE], atol=1e-6)
        np.testing.assert_allclose(m.distance(uv), CHAINAGE, atol=1e-6)
    # the rows of a range's ends are those of the curved centre line
    np.testing.assert_allclose(curved.matrix("H200-250").rows, CURVE.ground([0, 0], [200, 250])[:, 1], atol=1e-6)


def test_straight_marks_of_a_curve_would_be_biased_between_the_marks():
    """Why: the same marks taken as a straight track put the track between them up to a metre off."""
    straight = calibrate(MARKS, track="straight")
    assert straight.centreline is None
    uv = CURVE.ground(np.zeros(3), [333.0, 475.0, 575.0])
    assert np.max(np.abs(straight.full_range.distance(uv) - [333.0, 475.0, 575.0])) > 0.5


def test_noisy_marks_give_distances_to_a_fraction_of_a_percent():
    rng = np.random.default_rng(3)
    def jitter(point):
        return tuple(np.add(point, rng.normal(0, 0.05, 2)))

    noisy = MARKS.model_copy(update={"marks": [k.model_copy(update={"left": jitter(k.left), "right": jitter(k.right)}) for k in MARKS.marks]})
    cal = calibrate(noisy, method="lstsq")
    assert cal.centreline.radius_m == pytest.approx(2000.0, rel=0.02)
    uv = CURVE.ground(np.zeros(5), [125.0, 275.0, 425.0, 525.0, 575.0])
    assert np.max(np.abs(cal.full_range.distance(uv) / [125.0, 275.0, 425.0, 525.0, 575.0] - 1)) < 0.002


def test_straight_marks_are_calibrated_as_before():
    auto = calibrate(STRAIGHT_MARKS)
    assert auto.centreline is None and "centreline" not in auto.to_dict()
    assert auto.to_dict() == calibrate(STRAIGHT_MARKS, track="straight").to_dict()
    uv = STRAIGHT.ground([0.0, 1.0], [500.0, 900.0])
    np.testing.assert_array_equal(auto.full_range.world(uv), auto.full_range.ground(uv))


def test_a_curve_forced_on_straight_marks_gives_the_straight_distances():
    forced = calibrate(STRAIGHT_MARKS, track="curved")
    uv = STRAIGHT.ground([0.0, 1.0, -2.0], [420.0, 700.0, 930.0])
    np.testing.assert_allclose(forced.full_range.distance(uv), [420.0, 700.0, 930.0], atol=1e-3)


def test_a_saved_curved_calibration_reproduces_its_centre_line(curved, tmp_path):
    path = tmp_path / "cal.yaml"
    curved.save(path)
    block = yaml.safe_load(path.read_text())["centreline"]
    assert block["shape"] == "curved" and block["radius_m"] == pytest.approx(2000.0)
    loaded = load_calibration(path)
    assert loaded.centreline == curved.centreline
    uv = CURVE.ground(LATERAL, CHAINAGE)
    for name, m in curved.matrices.items():
        np.testing.assert_allclose(loaded.matrix(name).world(uv), m.world(uv), rtol=1e-12, atol=1e-9)


def test_a_file_without_a_centre_line_is_straight(tmp_path):
    path = tmp_path / "cal.yaml"
    calibrate(STRAIGHT_MARKS).save(path)
    assert load_calibration(path).centreline is None


def test_bad_curves_are_one_line_errors(tmp_path):
    two = MARKS.model_copy(update={"marks": MARKS.marks[:2]})
    assert calibrate(two).centreline is None  # auto: two distances cannot show a curve
    with pytest.raises(CalibrationError, match=r"^marks.yaml: a curved track needs rail marks at 3 or more distances, got 2$"):
        calibrate(two, track="curved", source="marks.yaml")
    with pytest.raises(CalibrationError, match="unknown track shape 'bent'; use one of: auto, straight, curved"):
        calibrate(MARKS, track="bent")
    path = tmp_path / "cal.yaml"
    data = calibrate(MARKS).to_dict()
    data["centreline"]["curvature_per_m"] = 0.0
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(CalibrationError, match=r"cal.yaml: centreline: curvature_per_m must be a finite non-zero number, got 0.0$"):
        load_calibration(path)
    data["centreline"] = {"start_m": -5, "curvature_per_m": 0.001}
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(CalibrationError, match=r"cal.yaml: centreline.start_m: "):
        load_calibration(path)


def test_track_and_ground_points_convert_both_ways():
    line = Centreline(120.0, -1 / 800.0)  # a left-hand curve
    track = np.c_[[-3.0, 0.0, 2.0, 0.5, 1.0], [10.0, 119.0, 200.0, 450.0, 900.0]]
    ground = line.to_ground(track)
    np.testing.assert_allclose(ground[:2], track[:2])  # before the curve: the straight's own
    assert ground[4, 0] < -100  # turning left
    np.testing.assert_allclose(line.to_track(ground), track, atol=1e-9)
    assert np.isnan(line.to_track([[np.nan, np.nan]])).all()


@pytest.mark.parametrize("start_m, radius_m, yaw_deg", [(100.0, -1500.0, 1.5), (250.0, 3000.0, -1.0), (0.0, 2000.0, -1.5)])
def test_left_and_right_curves_starting_anywhere_are_recovered(start_m, radius_m, yaw_deg):
    """A curve that starts before the nearest mark in view (0 m here, marks from 50 m) leaves
    its start undetermined (the stretch before the marks is not seen): any start up to the
    nearest mark fits, and the distances from it on are the same."""
    cam = CurvedTrackCamera(curve_start_m=start_m, radius_m=radius_m, yaw_deg=yaw_deg)
    marks = cam.marks(range(50, 601, 50))
    marks = marks.model_copy(update={"marks": [k for k in marks.marks if 0 <= min(k.left[0], k.right[0]) and max(k.left[0], k.right[0]) <= 640]})
    cal = calibrate(marks)
    assert cal.centreline.radius_m == pytest.approx(radius_m, rel=1e-6)
    near = float(marks.distances.min())
    if start_m >= near:
        assert cal.centreline.start_m == pytest.approx(start_m, abs=1e-6)
    else:  # every start up to the nearest mark puts every mark on the arc
        assert cal.centreline.start_m <= near + 1e-6
    chainage = np.array([near + 25.0, 333.0, 575.0])
    np.testing.assert_allclose(cal.full_range.distance(cam.ground([0.0, 1.0, -2.0], chainage)), chainage, atol=1e-6)
