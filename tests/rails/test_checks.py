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
