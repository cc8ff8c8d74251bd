"""The on-track test of Rails: between the rails widened by the clearance, and continued a
little above the rails' top where the finder says so (``reach_rows``)."""

import numpy as np

from fuzzyh_batch.types import Rails

# Rails meeting at (320, 40): 40 px apart at row 100, 240 px at row 400.
LEFT = [[300.0, 100.0], [200.0, 400.0]]
RIGHT = [[340.0, 100.0], [440.0, 400.0]]


def test_clearance_is_converted_through_the_gauge_at_the_row():
    rails = Rails(LEFT, RIGHT, gauge_m=1.435, clearance_m=0.7175)  # half a gauge each side
    u = np.array([319.0, 281.0, 279.0, 359.0, 361.0, 81.0, 79.0])
    v = np.array([100.0, 100.0, 100.0, 100.0, 100.0, 400.0, 400.0])
    assert rails.contains(u, v).tolist() == [True, True, False, True, False, True, False]
    assert rails.contains(u, v, clearance_m=0.0).tolist() == [True, False, False, False, False, False, False]


def test_unknown_rows_are_off_track_unless_within_reach():
    rails = Rails(LEFT, RIGHT, clearance_m=0.0)
    assert not rails.contains(320.0, 90.0) and not rails.contains(320.0, 401.0)
    reaching = Rails(LEFT, RIGHT, clearance_m=0.0, reach_rows=30.0)
    # Continued along the rails' lines: at row 80 they are at 306.7 and 333.3.
    assert reaching.contains([320.0, 307.0, 306.0, 333.0, 334.0], [80.0] * 5).tolist() == [True, True, False, True, False]
    assert not reaching.contains(320.0, 69.0)  # beyond the reach
    assert not reaching.contains(320.0, 401.0)  # only above the top, not below the bottom
    # Never past where the continued lines meet.
    assert Rails(LEFT, RIGHT, reach_rows=80.0).contains(320.0, 45.0)
    assert not Rails(LEFT, RIGHT, reach_rows=80.0).contains(320.0, 35.0)
    assert reaching.u_at(80.0)[0] != reaching.u_at(80.0)[0]  # u_at itself stays NaN there


def test_positional_construction_is_unchanged():
    rails = Rails(LEFT, RIGHT, 1.5, 0.25)
    assert (rails.gauge_m, rails.clearance_m, rails.reach_rows) == (1.5, 0.25, 0.0)


def test_finders_set_a_reach(scene_factory):
    from fuzzyh_batch.plugins import get_registry
    from fuzzyh_batch.rails.region_growing import RegionGrowingParams

    scene = scene_factory(max_distance_m=600.0)
    rails = get_registry().get("rails", "region-growing").build(RegionGrowingParams()).find(scene.frame())
    gauge_top = float(rails.gauge_px(rails.top_row))
    assert rails.reach_rows >= 2 * gauge_top
    mid = 0.5 * sum(rails.u_at(rails.top_row))
    assert rails.contains(mid, rails.top_row - gauge_top)
