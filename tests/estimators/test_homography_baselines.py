"""The baselines `pinhole-height` and `rail-gauge`."""

import numpy as np
import pytest
from calib_flat_track import FlatTrackCamera, build_estimator as build
from pydantic import ValidationError

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.types import (
    REASON_ABOVE_HORIZON,
    REASON_EXTRAPOLATED,
    REASON_INVALID,
    REASON_NO_RAILS,
    REASON_UNSUPPORTED,
    Detections,
    Frame,
    Rails,
)

CAM = FlatTrackCamera()  # pitch only: the gauge law is exact
FRAME = Frame("rec", 0, 0, np.zeros((480, 640), np.uint8))


@pytest.fixture
def cal_path(tmp_path):
    path = tmp_path / "cal.yaml"
    calibrate(CAM.marks(range(200, 951, 50))).save(path)
    return path


def boxes_at(distances, lateral=0.0):
    return CAM.person_boxes(distances, lateral)


def depth(d):
    """Depth along the optical axis of ground points at distance d (what a pinhole sees)."""
    return CAM.camera_points(np.c_[np.zeros_like(d), d, np.zeros_like(d)])[:, 2]


# ------------------------------------------------------------------ pinhole-height


def test_pinhole_height_with_a_given_focal_length():
    est = build("pinhole-height", focal_px=6000.0)
    dets = Detections([[0, 100, 4, 121], [0, 100, 4, 107], [0, 50, 4, 60]], label=["person", "person", "car"])
    r = est.estimate(FRAME, dets, None)
    np.testing.assert_allclose(r.metres[:2], [6000 * 1.75 / 21, 6000 * 1.75 / 7])
    assert np.isnan(r.metres[2]) and list(r.reasons) == [None, None, REASON_UNSUPPORTED]


def test_pinhole_height_per_class_and_default_height():
    est = build("pinhole-height", focal_px=5000.0, heights_m={"person": 1.8, "car": 1.5}, default_height_m=1.0)
    dets = Detections([[0, 0, 1, 10], [0, 0, 1, 10], [0, 0, 1, 10]], label=["person", "car", "dog"])
    np.testing.assert_allclose(est.estimate(FRAME, dets, None).metres, [900, 750, 500])


def test_pinhole_height_focal_from_the_calibration(cal_path):
    est = build("pinhole-height", calibration=cal_path)
    assert est.focal_px == pytest.approx(CAM.focal_px, rel=1e-3)
    d = np.array([200.0, 500.0, 900.0])
    r = est.estimate(FRAME, boxes_at(d), None)
    # The box height measures depth along the optical axis, which is within 0.1 % of the
    # distance along the track at these ranges (camera pitched ~1 degree).
    np.testing.assert_allclose(r.metres, d, rtol=2e-3)
    assert list(r.reasons) == [None] * 3


def test_pinhole_height_zero_height_box_is_invalid():
    r = build("pinhole-height", focal_px=6000.0).estimate(FRAME, Detections([[0, 10, 4, 10]], label=["person"]), None)
    assert np.isnan(r.metres[0]) and r.reasons[0] == REASON_INVALID


def test_pinhole_height_needs_a_focal_length():
    spec = get_registry().get("estimator", "pinhole-height")
    with pytest.raises(ValidationError, match="set focal_px or calibration"):
        spec.params.model_validate({})
    with pytest.raises(ValidationError, match="positive"):
        spec.params.model_validate({"focal_px": 100, "heights_m": {"person": 0}})


# ------------------------------------------------------------------ rail-gauge


def frame_rails(d_from=150.0, d_to=1000.0):
    d = np.linspace(d_from, d_to, 200)
    return Rails(CAM.ground(np.full(d.shape, -CAM.gauge_m / 2), d), CAM.ground(np.full(d.shape, CAM.gauge_m / 2), d))


def test_rail_gauge_from_the_calibration_marks_is_exact_on_a_flat_track(cal_path):
    est = build("rail-gauge", calibration=cal_path)
    d = np.array([200.0, 333.0, 610.0, 950.0])
    r = est.estimate(FRAME, boxes_at(d, lateral=[0, 2, -3, 0]), None)
    # Marks are saved to 1e-4 px: at 950 m that is a few centimetres.
    np.testing.assert_allclose(r.metres, d, rtol=1e-4)
    assert list(r.reasons) == [None] * 4


def test_rail_gauge_from_the_frame_rails(cal_path):
    est = build("rail-gauge", calibration=cal_path)
    d = np.array([160.0, 420.0, 990.0])
    r = est.estimate(FRAME, boxes_at(d), frame_rails())
    np.testing.assert_allclose(r.metres, d, rtol=1e-4)
    assert list(r.reasons) == [REASON_EXTRAPOLATED, None, REASON_EXTRAPOLATED]
    # Rails known only near the camera: the far object falls back to the marks.
    r = est.estimate(FRAME, boxes_at(d), frame_rails(150, 500))
    np.testing.assert_allclose(r.metres, d, rtol=1e-3)


def test_rail_gauge_uses_the_measured_gauge_not_the_marks(cal_path):
    """Frame rails drawn 10 % wider than the marks say: the estimate follows the frame."""
    est = build("rail-gauge", calibration=cal_path)
    rails = frame_rails()
    centre = (rails.left + rails.right) / 2
    wide = Rails(centre + (rails.left - centre) * 1.1, centre + (rails.right - centre) * 1.1)
    d = np.array([500.0])
    assert est.estimate(FRAME, boxes_at(d), wide).metres[0] < 0.95 * 500
    off = build("rail-gauge", calibration=cal_path, use_frame_rails=False)
    assert off.estimate(FRAME, boxes_at(d), wide).metres[0] == pytest.approx(500, rel=1e-4)


def test_rail_gauge_above_the_vanishing_point_is_nan(cal_path):
    est = build("rail-gauge", calibration=cal_path)
    vanish_v = CAM.horizon_v(320.0)
    dets = Detections([[318, vanish_v - 20, 322, vanish_v - 3], [318, 0, 322, 5]])
    r = est.estimate(FRAME, dets, None)
    assert np.isnan(r.metres).all() and list(r.reasons) == [REASON_ABOVE_HORIZON] * 2


def test_rail_gauge_without_rails_or_calibration_is_no_rails():
    est = build("rail-gauge", focal_px=6000.0)
    dets = boxes_at(np.array([300.0, 600.0]))
    r = est.estimate(FRAME, dets, None)
    assert np.isnan(r.metres).all() and list(r.reasons) == [REASON_NO_RAILS] * 2
    r = est.estimate(FRAME, dets, frame_rails())
    # f * gauge / g is the depth along the optical axis.
    np.testing.assert_allclose(r.metres, depth(np.array([300.0, 600.0])), rtol=1e-6)
    assert list(r.reasons) == [None, None]


def test_rail_gauge_needs_a_law():
    spec = get_registry().get("estimator", "rail-gauge")
    with pytest.raises(ValidationError, match="set focal_px or calibration"):
        spec.params.model_validate({})


def test_rail_gauge_counts_where_its_gauge_came_from(cal_path):
    """Measured on the found rails only (an extrapolated track is a model, not a measurement);
    the manifest gets how often the marks stood in."""
    est = build("rail-gauge", calibration=cal_path)
    rails = frame_rails(150, 1000)
    found_to = float(CAM.ground([0.0], [500.0])[0, 1])  # found up to 500 m, extrapolated beyond
    rails = Rails(rails.left, rails.right, found_top_row=found_to)
    d = np.array([300.0, 450.0, 800.0])
    wide = Rails(rails.left, rails.right + [[3.0, 0.0]], found_top_row=found_to)  # right rail 3 px off
    r = est.estimate(FRAME, boxes_at(d), wide)
    assert r.metres[0] < 0.97 * 300 and r.metres[1] < 0.97 * 450  # measured on the (wide) found rails
    assert r.metres[2] == pytest.approx(800, rel=1e-3)  # the marks' gauge beyond the found rails
    est.estimate(FRAME, boxes_at(d), None)  # no rails: the marks for all three
    assert est.counts() == {"gauge_from_rails": 2, "gauge_from_marks": 4, "no_gauge": 0}
    no_marks = build("rail-gauge", focal_px=4000.0)
    no_marks.estimate(FRAME, boxes_at(d), rails)
    assert no_marks.counts() == {"gauge_from_rails": 2, "gauge_from_marks": 0, "no_gauge": 1}


def flared_at(rails: Rails, v_foot: float, rows: float = 5.0, px: float = 0.7) -> Rails:
    """The rails from ``v_foot`` down, bent outwards over ``rows`` rows (``px`` at the foot
    row, falling off linearly), as a warm person standing just inside them makes a finder
    report them."""
    v = np.concatenate([[v_foot], np.arange(np.ceil(v_foot), rails.bottom_row)])
    bend = px * np.clip(1 - (v - v_foot) / rows, 0, 1)
    ul, ur = rails.u_at(v)
    return Rails(np.c_[ul - bend, v], np.c_[ur + bend, v])


def test_rail_gauge_at_feet_beside_the_rails_takes_the_marks_where_the_rails_follow_them(cal_path):
    """A person standing on the track, just inside a rail: the found rails flare at the feet.
    The rows clear of the person follow the marks, so the marks' gauge stands for the feet;
    with no one there, the found rails' own gauge at that row."""
    est = build("rail-gauge", calibration=cal_path)
    person = boxes_at(np.array([700.0]), lateral=0.45)
    v_foot = float(person.foot_points[0, 1])
    rails = flared_at(frame_rails(150, 1000), v_foot)
    assert est.estimate(FRAME, person, rails).metres[0] == pytest.approx(700, rel=1e-3)
    assert est.counts() == {"gauge_from_rails": 0, "gauge_from_marks": 1, "no_gauge": 0}
    # The same rails with only a person 6 m beside the track at that row: the flared row counts.
    aside = boxes_at(np.array([700.0]), lateral=6.0)
    assert est.estimate(FRAME, aside, rails).metres[0] < 0.92 * 700
    assert est.counts()["gauge_from_rails"] == 1


def test_rail_gauge_at_feet_beside_the_rails_keeps_a_frame_that_leaves_the_marks(cal_path):
    """The track where the frame's rails are 10 % wider than the marks say (a grade, a camera
    mounted otherwise): the rails clear of the person do not follow the marks, so the frame's
    own gauge at the feet stands, and so it does without marks to compare with."""
    rails = frame_rails(150, 1000)
    centre = (rails.left + rails.right) / 2
    wide = Rails(centre + (rails.left - centre) * 1.1, centre + (rails.right - centre) * 1.1)
    person = boxes_at(np.array([700.0]), lateral=0.45)
    est = build("rail-gauge", calibration=cal_path)
    assert est.estimate(FRAME, person, wide).metres[0] == pytest.approx(700 / 1.1, rel=0.01)
    assert est.counts()["gauge_from_rails"] == 1
    no_marks = build("rail-gauge", focal_px=CAM.focal_px)
    flared = flared_at(frame_rails(150, 1000), float(person.foot_points[0, 1]))
    assert no_marks.estimate(FRAME, person, flared).metres[0] < 0.92 * depth(np.array([700.0]))[0]
