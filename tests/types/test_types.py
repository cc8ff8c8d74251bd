"""The shared data model."""

from __future__ import annotations

import numpy as np
import pytest

from fuzzyh_batch.types import (
    REASON_ABOVE_HORIZON,
    REASON_EXTRAPOLATED,
    REASON_INVALID,
    Detection,
    Detections,
    DistanceEstimates,
    Frame,
    Rails,
)


def test_detection_foot_point_is_the_bottom_centre():
    d = Detection(10, 20, 14, 40, 0.9, "person")
    assert d.foot_point == (12.0, 40.0) and d.height == 20 and d.track_id is None


def test_detections_columns_and_items_agree():
    dets = Detections([[0, 0, 2, 4], [10, 10, 20, 30]], [0.5, 0.7], ["person", "car"], [-1, 7])
    assert len(dets) == 2
    np.testing.assert_array_equal(dets.foot_points, [[1, 4], [15, 30]])
    np.testing.assert_array_equal(dets.heights, [4, 20])
    assert dets[1] == Detection(10, 10, 20, 30, 0.7, "car", 7) and dets[0].track_id is None
    assert list(dets) == [dets[0], dets[1]]
    sub = dets[np.array([False, True])]
    assert len(sub) == 1 and sub[0].label == "car"
    both = Detections.concatenate([dets, Detections.empty(), sub])
    assert len(both) == 3 and both.label.tolist() == ["person", "car", "car"]
    assert Detections.from_list([dets[1]])[0] == dets[1]


def test_frame_properties_for_mono_and_colour_8_and_16_bit():
    mono16 = Frame("r", 3, 1_500_000_000, np.zeros((480, 640), np.uint16))
    colour = Frame("r", 4, 0, np.zeros((10, 20, 3), np.uint8))
    assert (mono16.width, mono16.height, mono16.is_colour, mono16.timestamp_s) == (640, 480, False, 1.5)
    assert colour.is_colour and colour.width == 20


def make_rails() -> Rails:
    # converging straight rails: gauge 100 px at row 400, 10 px at row 200
    return Rails(left=[[300, 400], [315, 200]], right=[[325, 200], [400, 400]], gauge_m=1.435)


def test_rails_u_at_a_row_and_gauge_in_pixels():
    rails = make_rails()
    ul, ur = rails.u_at([200, 300, 400])
    np.testing.assert_allclose(ul, [315, 307.5, 300])
    np.testing.assert_allclose(ur, [325, 362.5, 400])
    np.testing.assert_allclose(rails.gauge_px([400, 200]), [100, 10])
    assert (rails.top_row, rails.bottom_row) == (200, 400)
    assert np.isnan(rails.u_at(100)[0]) and np.isnan(rails.gauge_px(450))


def test_on_track_test_widens_the_rails_by_the_clearance_in_metres():
    rails = make_rails()
    u = np.array([350, 299, 290, 410, 350])
    v = np.array([400, 400, 400, 400, 100])
    assert rails.contains(u, v).tolist() == [True, False, False, False, False]
    # 0.1435 m clearance = a tenth of the gauge = 10 px at row 400
    assert rails.contains(u, v, clearance_m=0.1435).tolist() == [True, True, True, True, False]
    wide = Rails(rails.left, rails.right, clearance_m=0.1435)
    assert wide.contains(u, v).tolist() == [True, True, True, True, False]


def test_rails_need_two_points():
    with pytest.raises(ValueError):
        Rails(left=[[1, 2]], right=[[3, 4], [5, 6]])


def test_sanitised_estimates_never_carry_negative_or_infinite_numbers():
    est = DistanceEstimates("h", [500.0, -3.0, np.inf, np.nan, 1200.0], [None, None, None, REASON_ABOVE_HORIZON, REASON_EXTRAPOLATED])
    clean = est.sanitised()
    assert clean.metres[0] == 500 and clean.metres[4] == 1200 and np.isnan(clean.metres[1:4]).all()
    assert clean.reasons.tolist() == [None, REASON_INVALID, REASON_INVALID, REASON_ABOVE_HORIZON, REASON_EXTRAPOLATED]
    assert clean[3].reason == REASON_ABOVE_HORIZON and not clean[3].valid and clean[0].valid
