"""compensate: rails | none, on every calibration-based estimator: a foot point corrected by the
frame's pitch offset is where the calibration expects it."""

from dataclasses import replace

import numpy as np
import pytest
from calib_flat_track import FlatTrackCamera, build_estimator as build

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.types import Frame, Rails

CAL = FlatTrackCamera(focal_px=4200.0, camera_height_m=2.4, pitch_deg=1.5)
SHAKEN = replace(CAL, pitch_deg=CAL.pitch_deg - 0.04)  # pitched up: the scene 2.9 px lower
OFFSET = float(SHAKEN.vanishing_point([0, 1, 0])[1] - CAL.vanishing_point([0, 1, 0])[1])
FRAME = Frame("rec", 0, 0, np.zeros((480, 640), np.uint8))
DISTANCES = np.array([420.0, 560.0, 700.0, 830.0, 940.0])
GROUND = [
    ("homography", {}),
    ("multi-homography", {}),
    ("fuzzyh", {}),
    ("rail-gauge", {"use_frame_rails": False}),  # the marks' gauge at the (corrected) foot row
]


@pytest.fixture(scope="module")
def cal_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("cal") / "cal.yaml"
    calibrate(CAL.marks(range(50, 1001, 50))).save(path)
    return path


@pytest.mark.parametrize("name, params", GROUND)
def test_the_pitch_offset_on_the_rails_corrects_the_foot_points(cal_path, name, params):
    people = SHAKEN.person_boxes(DISTANCES, lateral=[0.3, -0.5, 0.0, 0.5, -0.2])
    rails = SHAKEN.rails()
    rails.pitch_offset_px = OFFSET
    corrected = build(name, calibration=cal_path, **params).estimate(FRAME, people, rails)
    as_seen = build(name, calibration=cal_path, compensate="none", **params).estimate(FRAME, people, rails)
    np.testing.assert_allclose(corrected.metres, DISTANCES, rtol=2e-3)
    # 2.9 px is a third of the distance at 940 m: what the camera's pitch costs uncorrected
    assert np.abs(as_seen.metres / DISTANCES - 1).max() > 0.2


@pytest.mark.parametrize("name, params", GROUND)
def test_without_an_offset_or_with_compensate_none_nothing_changes(cal_path, name, params):
    people = SHAKEN.person_boxes(DISTANCES)
    unknown = SHAKEN.rails()  # the frame's pitch not measured
    known = SHAKEN.rails()
    known.pitch_offset_px = OFFSET
    today = build(name, calibration=cal_path, **params).estimate(FRAME, people, unknown)
    off = build(name, calibration=cal_path, compensate="none", **params).estimate(FRAME, people, known)
    no_rails = build(name, calibration=cal_path, **params).estimate(FRAME, people, None)
    assert np.array_equal(today.metres, off.metres, equal_nan=True) and list(today.reasons) == list(off.reasons)
    if name != "rail-gauge":  # which measures on the frame's rails when it may
        assert np.array_equal(today.metres, no_rails.metres, equal_nan=True)


def test_rail_gauge_on_the_frame_s_rails_needs_no_correction(cal_path):
    """The frame's own rails moved with the picture: their gauge at the foot row is right."""
    people = SHAKEN.person_boxes(DISTANCES)
    rails = SHAKEN.rails(far_m=2000.0)
    rails.pitch_offset_px = OFFSET
    for compensate in ("rails", "none"):
        got = build("rail-gauge", calibration=cal_path, compensate=compensate).estimate(FRAME, people, rails)
        np.testing.assert_allclose(got.metres, DISTANCES, rtol=2e-3)


def test_rail_gauge_measures_only_where_both_rails_were_found(cal_path):
    """Above ``gauge_top_row`` one rail was hidden (behind a person) and follows the seen one:
    its gauge there is the finder's model, not a measurement. A model 10 % narrow there does
    not reach the distances: the marks' gauge (corrected for the pitch) stands for them."""
    people = SHAKEN.person_boxes(DISTANCES)
    seen = SHAKEN.rails(far_m=2000.0)
    feet = people.foot_points[:, 1]
    cut = float(feet[2])  # the feet of the person at 700 m: both rails measured from there down
    rows = seen.right[:, 1]
    ul, ur = seen.u_at(rows)
    right = seen.right.copy()
    right[rows < cut, 0] = (ul + 0.9 * (ur - ul))[rows < cut]
    for gauge_top, good in ((cut, True), (None, False)):
        rails = Rails(seen.left, right, gauge_m=seen.gauge_m, gauge_top_row=gauge_top)
        rails.pitch_offset_px = OFFSET
        got = build("rail-gauge", calibration=cal_path).estimate(FRAME, people, rails).metres
        np.testing.assert_allclose(got[:3], DISTANCES[:3], rtol=2e-3)
        assert (np.abs(got[3:] / DISTANCES[3:] - 1).max() < 2e-3) == good


def test_pinhole_height_is_not_a_ground_plane_method(cal_path):
    with pytest.raises(ValueError, match="compensate"):
        build("pinhole-height", calibration=cal_path, compensate="rails")
