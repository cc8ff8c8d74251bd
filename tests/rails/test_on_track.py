"""The on-track test of Rails: between the rails widened by the clearance, on the rows the
finder found or extrapolated (``found_top_row``, ``found()``, ``extrapolated_part()``)."""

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


def test_unknown_rows_are_off_track():
    rails = Rails(LEFT, RIGHT, clearance_m=0.0)
    assert not rails.contains(320.0, 90.0) and not rails.contains(320.0, 401.0)
    assert rails.found_top_row == rails.top_row == 100.0 and not rails.extrapolated
    assert rails.found() is rails and rails.extrapolated_part() is None


def test_extrapolated_rows_count_for_on_track_but_not_as_found():
    # Found from row 200 down, extrapolated up to row 100 (the same lines).
    rails = Rails(LEFT, RIGHT, clearance_m=0.0, found_top_row=200.0)
    assert rails.extrapolated and rails.top_row == 100.0
    # At row 150 the rails are at 283.3 and 356.7: on the track there, though extrapolated.
    assert rails.contains([320.0, 284.0, 282.0], [150.0] * 3).tolist() == [True, True, False]
    assert not rails.contains(320.0, 95.0)  # beyond the extrapolation: unknown
    found = rails.found()
    assert (found.top_row, found.found_top_row, found.bottom_row) == (200.0, 200.0, 400.0)
    assert np.allclose(found.u_at(200.0), (266.6666667, 373.3333333))
    assert not found.contains(320.0, 150.0)  # measuring code sees only the found rows
    left, right = rails.extrapolated_part()
    assert left[0, 1] == 100.0 and left[-1, 1] == 200.0 and np.allclose(right[:, 0], [340.0, 373.3333333])
    # found_top_row is kept between the top and the bottom row.
    assert Rails(LEFT, RIGHT, found_top_row=50.0).found_top_row == 100.0
    assert Rails(LEFT, RIGHT, found_top_row=900.0).found_top_row == 400.0


def test_rows_with_one_rail_hidden_are_found_but_not_measured():
    # Both rails measured from row 250 down; from 200 to 250 one of them followed the other.
    rails = Rails(LEFT, RIGHT, found_top_row=200.0, gauge_top_row=250.0)
    assert rails.gauge_top_row == 250.0 and rails.found().gauge_top_row == 250.0
    assert rails.found().top_row == 200.0  # found all the same
    # Unset it is the found top; it is kept between the found top and the bottom row.
    assert Rails(LEFT, RIGHT, found_top_row=200.0).gauge_top_row == 200.0
    assert Rails(LEFT, RIGHT, found_top_row=200.0, gauge_top_row=150.0).gauge_top_row == 200.0
    assert Rails(LEFT, RIGHT, gauge_top_row=900.0).gauge_top_row == 400.0


def test_positional_construction_is_unchanged():
    rails = Rails(LEFT, RIGHT, 1.5, 0.25)
    assert (rails.gauge_m, rails.clearance_m, rails.found_top_row) == (1.5, 0.25, 100.0)


def test_finders_extrapolate_beyond_the_found_rails(scene_factory):
    """Beyond where the rails are found (too faint and too close together far away), the
    finders continue the track from a model of it, close to where it really is."""
    from fuzzyh_batch.plugins import get_registry

    scene = scene_factory()
    truth = scene.truth()
    for name in ("region-growing", "hough"):
        spec = get_registry().get("rails", name)
        rails = spec.build(spec.params()).find(scene.frame())
        assert rails.extrapolated, name
        v = np.arange(np.ceil(rails.top_row), rails.found_top_row)
        tl, tr = truth.u_at(v)
        ul, ur = rails.u_at(v)
        assert np.nanmax(np.abs(np.concatenate([ul - tl, ur - tr]))) < 2.0, name
        # on to three times as far as found (or a gauge of 1 px)
        assert float(rails.gauge_px(rails.top_row)) <= 0.4 * float(rails.gauge_px(rails.found_top_row))
        assert not spec.build(spec.params(extrapolate=False)).find(scene.frame()).extrapolated


def test_the_extrapolation_follows_a_curve_until_it_turns_flat(scene_factory):
    """On a curve seen from low down the far track turns flat in the image. The model (a
    parabola on the rails' own plane) follows it there, within a gauge out to 2.5 times as
    far as the rails were found; it stops before the rails run flatter than 30 px per row,
    where a fraction of a row spans the whole track."""
    from fuzzyh_batch.plugins import get_registry

    spec = get_registry().get("rails", "region-growing")
    scene = scene_factory(curvature=1 / 8000)
    rails = spec.build(spec.params()).find(scene.frame())
    beyond = rails.extrapolated_part()
    assert beyond is not None
    for poly in beyond:
        assert np.all(np.abs(np.diff(poly[:, 0]) / np.diff(poly[:, 1])) <= 30.0 + 1e-6)
    truth = scene.truth()
    v = beyond[0][:, 1]
    tl, tr = truth.u_at(v)
    found_y = scene.distance_at(rails.found_top_row)
    within = scene.distance_at(v) <= 2.5 * found_y
    flat = np.abs(np.gradient(tl, v)) > 4.0
    assert (within & flat).sum() >= 10  # the track does turn flatter than 4 px per row there
    err = np.maximum(np.abs(beyond[0][:, 0] - tl), np.abs(beyond[1][:, 0] - tr))
    assert np.all(err[within] < (tr - tl)[within])
