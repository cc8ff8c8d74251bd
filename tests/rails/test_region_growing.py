"""region-growing on the small track renderer of conftest: straight and curved track, both
polarities, 16-bit counts, the calibration hint, recovery after the rails are lost."""

import numpy as np
import pytest

from fuzzyh_batch.calibration import RailMark, RailMarks
from fuzzyh_batch.errors import CalibrationError, StageError
from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.rails.region_growing import RegionGrowingParams
from fuzzyh_batch.types import Frame, Rails


def finder(**params):
    return get_registry().get("rails", "region-growing").build(RegionGrowingParams(**params))


@pytest.mark.parametrize(
    "scene",
    [
        {},
        {"curvature": 1 / 40000},
        {"curvature": -1 / 60000, "lateral_m": 1.0},
        {"contrast": -6.0},
        {"dtype": np.uint16, "gain": 40.0},
    ],
    ids=["straight", "curved-right", "curved-left-offset", "dark-rails", "16-bit"],
)
def test_finds_both_rails_to_sub_pixel(scene, scene_factory, errors_of):
    s = scene_factory(**scene)
    rails = finder().find(s.frame())
    assert rails is not None
    mean_err, covered, _ = errors_of(rails, s.truth())
    assert mean_err < 0.25
    assert covered > 0.75  # the faint far rails (sub-pixel, 0.07 m) are not all found
    # Nothing found beyond the rails' end (the extrapolated track, which cannot see where
    # they end, may go on a row or two: it stops where its gauge is 3 px, here 2.9 km).
    assert errors_of(rails.found(), s.truth())[2] <= 0.5
    assert rails.clearance_m == 0.8 and rails.gauge_m == 1.435


def test_stops_where_the_rails_end(scene_factory, errors_of):
    s = scene_factory(max_distance_m=600.0)  # rails end at 600 m, ground beyond
    rails = finder().find(s.frame()).found()  # found rows only: beyond them the track is extrapolated
    mean_err, covered, above = errors_of(rails, s.truth())
    assert above <= 0.5 and covered > 0.9 and mean_err < 0.2


def test_follows_the_rails_from_frame_to_frame(scene_factory, errors_of):
    f = finder()
    for i in range(6):
        s = scene_factory(seed=i, yaw_px=0.8 * i)  # the image drifts sideways 0.8 px a frame
        rails = f.find(s.frame(i))
        assert rails is not None
        assert errors_of(rails, s.truth())[0] < 0.25


def test_recovers_after_the_rails_are_lost(scene_factory, errors_of):
    f = finder()
    s = scene_factory()
    assert f.find(s.frame(0)) is not None
    blank = np.random.default_rng(5).normal(100, 1.5, (480, 640)).clip(0, 255).astype(np.uint8)
    assert f.find(Frame("fixture", 1, 0, blank)) is None
    moved = scene_factory(seed=2, yaw_px=25.0)  # back, and far from where they were
    rails = f.find(moved.frame(2))
    assert rails is not None and errors_of(rails, moved.truth())[0] < 0.25


def test_tries_less_often_while_the_rails_stay_lost(scene_factory, monkeypatch):
    from fuzzyh_batch.rails.region_growing import RailTracker

    f = finder()
    tries = []
    original = RailTracker._acquire
    monkeypatch.setattr(RailTracker, "_acquire", lambda self, image: tries.append(1) or original(self, image))
    blank = Frame("fixture", 0, 0, np.full((480, 640), 100, np.uint8))
    for _ in range(16):
        assert f.find(blank) is None
    assert 4 <= len(tries) <= 8  # after 0, 1, 2, ... frames, not every frame
    # The rails are back: found again at the next try, at most 8 frames later.
    found_at = next((i for i in range(9) if f.find(scene_factory(seed=i).frame(30 + i)) is not None), None)
    assert found_at is not None


def test_polarity_restricts_the_sign(scene_factory):
    dark = scene_factory(contrast=-6.0).frame()
    assert finder(polarity="dark").find(dark) is not None
    wrong = finder(polarity="bright").find(dark)
    if wrong is not None:  # whatever it found, it is not the dark rails
        truth = scene_factory(contrast=-6.0).truth()
        v = np.arange(max(wrong.top_row, truth.top_row), min(wrong.bottom_row, truth.bottom_row))
        assert np.nanmean(np.abs(wrong.u_at(v)[0] - truth.u_at(v)[0])) > 1.0


def _marks_file(tmp_path, scene, distances=(100.0, 400.0, 900.0), size=(640, 480)):
    truth = scene.truth()
    marks = []
    for d in distances:
        v = scene.row_of(d)
        ul, ur = truth.u_at(v)
        marks.append(RailMark(distance_m=d, left=(float(ul), float(v)), right=(float(ur), float(v))))
    path = tmp_path / "marks.yaml"
    RailMarks(image_size=size, gauge_m=1.435, marks=marks).save(path)
    return path


def test_calibration_hint_and_gauge(tmp_path, scene_factory, errors_of):
    s = scene_factory(curvature=1 / 50000)
    path = _marks_file(tmp_path, s)
    rails = finder(calibration=path, clearance_m=0.3).find(s.frame())
    assert rails is not None and rails.clearance_m == 0.3
    # The marks were taken on this curve: their plane is not the track's beyond the found
    # rails, and the track is extrapolated only as far as the rails' own plane agrees.
    mean_err, covered, _ = errors_of(rails, s.truth())
    assert mean_err < 0.25 and covered > 0.85
    found_err, found_covered, _ = errors_of(rails.found(), s.truth())
    assert found_err < 0.1 and found_covered > 0.85  # the hint's band lost the curve; grown on from there


def test_calibration_of_another_image_size_is_a_stage_error(tmp_path, scene_factory):
    s = scene_factory()
    path = _marks_file(tmp_path, s, size=(320, 240))
    with pytest.raises(StageError, match=r"marks.yaml.*image_size \[320, 240\].*640x480"):
        finder(calibration=path).find(s.frame())


def test_broken_calibration_file_is_one_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("image_size: [640, 480]\nmarks: [{distance_m: 100}]\n")
    with pytest.raises(CalibrationError) as err:
        finder(calibration=path)
    assert "broken.yaml" in str(err.value) and "\n" not in str(err.value)


def test_on_track_test_through_the_gauge(scene_factory):
    """A foot point between the rails is on the track; beside them it is on the track only
    within the clearance (metres, converted through the gauge in pixels at its row)."""
    rails = finder(clearance_m=0.5).find(scene_factory().frame())
    v = np.array([300.0, 300.0, 300.0, 300.0, 300.0])
    ul, ur = rails.u_at(300.0)
    px_per_m = (ur - ul) / 1.435
    u = np.array([(ul + ur) / 2, ul - 0.4 * px_per_m, ul - 0.6 * px_per_m, ur + 0.4 * px_per_m, ur + 0.6 * px_per_m])
    assert rails.contains(u, v).tolist() == [True, True, False, True, False]
    assert rails.contains(u, v, clearance_m=0.0).tolist() == [True, False, False, False, False]
    # Above the found rails: on the extrapolated track, then unknown, not on track.
    assert rails.extrapolated
    mid = 0.5 * sum(rails.u_at(rails.found_top_row - 5))
    assert rails.contains(mid, rails.found_top_row - 5) and not rails.contains(mid, rails.top_row - 1)


def test_finder_output_is_a_valid_rails(scene_factory):
    rails = finder().find(scene_factory().frame())
    assert isinstance(rails, Rails)
    for poly in (rails.left, rails.right):
        assert np.all(np.diff(poly[:, 1]) > 0) and np.isfinite(poly).all()
    assert rails.bottom_row >= 470


@pytest.mark.parametrize("distance_m", [600.0, 800.0, 900.0])
def test_found_rails_reach_the_feet_of_people_standing_on_them(distance_m, scene_factory):
    """Two people on the rails far away (a row is 10-25 m there) hide them from their feet
    up. The found rails end within two rows of their feet (before, the unsure end rows,
    smoothed together with the people, were left out: 3-15 rows short), never beyond them,
    and on the rails up to there."""
    # Each 0.6 m beside the centre line, 0.5 m wide: each hides its rail from the feet up.
    scene = scene_factory(contrast=-20.0, noise=1.0, people=((distance_m, -0.6), (distance_m, 0.6)))  # rails 5-6 K colder
    feet = scene.row_of(distance_m)
    rails = finder().find(scene.frame())
    assert rails is not None
    assert feet - 0.5 <= rails.found_top_row <= feet + 2.0, (rails.found_top_row, feet)
    found = rails.found()
    v = np.arange(found.top_row, found.top_row + 6)
    err = np.abs(np.stack(found.u_at(v)) - np.stack(scene.truth().u_at(v)))
    assert err.max() < 0.35, err


def test_past_a_person_hiding_one_rail_the_other_is_followed_but_not_measured_as_a_pair(scene_factory):
    """A person on the right rail at 500 m hides it from the feet up; the left rail is seen
    beyond and the hidden one follows it towards their vanishing point: the track is found
    past the person, and ``gauge_top_row`` says from where only one rail was measured."""
    scene = scene_factory(contrast=-20.0, noise=1.0, people=((500.0, 0.6),))
    feet = scene.row_of(500.0)
    rails = finder().find(scene.frame())
    assert rails.found_top_row < scene.row_of(700.0)  # found far past the person
    assert feet - 0.5 <= rails.gauge_top_row <= feet + 6.0, (rails.gauge_top_row, feet)
    found = rails.found()
    v = np.arange(found.top_row, feet - 1.0)
    err = np.abs(np.stack(found.u_at(v)) - np.stack(scene.truth().u_at(v)))
    assert err.max() < 0.5, err
