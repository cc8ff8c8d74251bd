"""continue_hidden_rail: a rail hidden beyond a person follows the one still seen, towards
their common vanishing point, only where the ratio of their distances from it holds."""

import numpy as np

from fuzzyh_batch.rails.checks import continue_hidden_rail
from fuzzyh_batch.rails.curve import RailCurve

# Straight rails of a flat track meeting at (320, 100): the left one from (220, 400), the
# right one from (460, 400).
V_VP, U_VP = 100.0, 320.0


def rail(u_bottom: float, top: int, bend=None) -> RailCurve:
    v = np.arange(top, 401, dtype=np.float64)
    u = U_VP + (u_bottom - U_VP) * (v - V_VP) / (400.0 - V_VP)
    if bend is not None:
        u = u + bend(v)
    return RailCurve(top, u)


def test_the_hidden_rail_follows_the_seen_one_by_their_ratio():
    seen, hidden = rail(220.0, 130), rail(460.0, 250)  # the right rail hidden above row 250
    got = continue_hidden_rail(seen, hidden, min_gauge_px=3.0)
    assert got is not None
    left, right = got
    assert right.top == left.top < 250 and right.derived_rows == 250 - right.top
    v = np.arange(right.top, 250, dtype=np.float64)
    truth = U_VP + (460.0 - U_VP) * (v - V_VP) / 300.0
    np.testing.assert_allclose(right.at(v), truth, atol=1e-6)
    # ... up to where the gauge falls below min_gauge_px
    assert float(right.at(np.array([right.top]))[0] - left.at(np.array([right.top]))[0]) >= 3.0 - 1e-9


def test_no_continuation_where_the_ratio_misses_the_hidden_rail():
    # The hidden rail bends away near its end (a curve, lens distortion): the ratio fitted
    # just below its end misses it farther down by more than a quarter of a pixel.
    bend = lambda v: 0.002 * np.clip(290.0 - v, 0, None) ** 2  # noqa: E731
    seen, hidden = rail(220.0, 130), rail(460.0, 250, bend)
    assert continue_hidden_rail(seen, hidden, min_gauge_px=3.0) is None
    assert continue_hidden_rail(seen, hidden, min_gauge_px=3.0, max_ratio_error_px=50.0) is not None
    # The seen rail must reach above the hidden one's end.
    assert continue_hidden_rail(rail(220.0, 260), hidden, min_gauge_px=3.0) is None


def test_a_curve_continues_along_the_lines_through_its_end_rows():
    bent = rail(220.0, 150, bend=lambda v: 1e-4 * (v - 150.0) ** 2)
    top_line = np.polyfit(bent.v[:12], bent.u[:12], 1)
    bottom_line = np.polyfit(bent.v[-12:], bent.u[-12:], 1)
    above, below = np.array([120.0, 149.0]), np.array([401.0, 430.0])
    for _ in range(2):  # asked again, the same (the lines are kept with the curve)
        np.testing.assert_allclose(bent.at(above), np.polyval(top_line, above), atol=1e-9)
        np.testing.assert_allclose(bent.at(below), np.polyval(bottom_line, below), atol=1e-9)
    np.testing.assert_array_equal(bent.at(np.array([150.0, 300.0])), bent.u[[0, 150]])
    short = RailCurve(10, np.array([5.0]))
    np.testing.assert_array_equal(short.at(np.array([5.0, 10.0, 20.0])), [5.0, 5.0, 5.0])


def test_a_curve_on_a_run_of_rows_is_what_at_gives_there():
    bent = rail(220.0, 150, bend=lambda v: 1e-4 * (v - 150.0) ** 2)
    # Inside, above, below, across either end and across both, one row, none.
    for first, stop in [(200, 260), (120, 140), (420, 450), (130, 170), (390, 420), (100, 460), (150, 151), (200, 200)]:
        rows = np.arange(first, stop, dtype=np.float64)
        np.testing.assert_array_equal(bent.on_rows(first, stop), bent.at(rows))
    short = RailCurve(10, np.array([5.0]))
    np.testing.assert_array_equal(short.on_rows(5, 12), [5.0] * 7)
