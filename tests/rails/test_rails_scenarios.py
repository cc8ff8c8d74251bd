"""What the rail finders must show on the synthetic scenarios: both rails found in at least
98 % of the frames, mean |u error| at most 1 px on every row where the true gauge is at
least 4 px, nothing reported above where the rails end; on 8- and 16-bit frames, with the
rails darker or brighter than the ballast."""

import numpy as np
import pytest

from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.rails.hough import HoughParams
from fuzzyh_batch.rails.region_growing import RegionGrowingParams
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.types import Frame

# A second of consecutive frames (tracking), then frames spread over the recording (the
# camera has vibrated, people have moved: the finder must keep up or recover).
SEQUENCE = list(range(0, 24)) + list(range(60, 600, 45))


def region_growing(**params):
    return get_registry().get("rails", "region-growing").build(RegionGrowingParams(**params))


def assert_meets_goal(result, min_coverage):
    assert result.found_fraction >= 0.98, result
    assert max(result.frame_errors) <= 1.0, result
    assert result.row_error_max <= 1.0, result
    assert result.above_max <= 0.5, result  # never above the rails' end (half a row: the truth is sub-pixel)
    assert result.coverage >= min_coverage, result


@pytest.mark.e2e
@pytest.mark.parametrize(
    "scenario, min_coverage",
    [("paper-site", 0.9), ("curved", 0.75), ("hilly", 0.8), ("night-noisy", 0.75), ("angled-camera", 0.8)],
)
def test_region_growing_on_scenarios(scenario, min_coverage, score):
    result = score(region_growing(), Renderer(load_scenario(scenario)), SEQUENCE)
    assert_meets_goal(result, min_coverage)
    # Far better than the goal where the image is clean.
    if scenario in ("paper-site", "hilly"):
        assert np.mean(result.frame_errors) <= 0.1


@pytest.mark.e2e
def test_region_growing_on_16_bit_counts(score):
    """night-noisy is 16-bit: give the finder the raw radiometric counts (0.01 K) instead of
    the display image."""
    renderer = Renderer(load_scenario("night-noisy"))

    def raw(frame: Frame) -> Frame:
        assert frame.raw is not None and frame.raw.dtype == np.uint16
        return Frame(frame.recording, frame.index, frame.timestamp_ns, frame.raw)

    result = score(region_growing(), renderer, SEQUENCE[:12] + SEQUENCE[-4:], frame_of=raw)
    assert_meets_goal(result, 0.75)


def _inverted(frame: Frame) -> Frame:
    return Frame(frame.recording, frame.index, frame.timestamp_ns, 255 - frame.image)


@pytest.mark.e2e
@pytest.mark.parametrize("polarity", ["auto", "bright"])
def test_region_growing_on_bright_rails(polarity, score):
    """The scenarios' rails are colder than the ballast (dark on white-hot); inverted (a
    black-hot palette) they are bright. 'auto' finds them either way."""
    renderer = Renderer(load_scenario("paper-site"))
    result = score(region_growing(polarity=polarity), renderer, SEQUENCE[:8] + SEQUENCE[-3:], frame_of=_inverted)
    assert_meets_goal(result, 0.9)


def test_wrong_polarity_finds_no_rails_where_they_are():
    """Told the rails are bright when they are dark, the finder must not report the dark
    rails (whatever bright lines it may lock on to are elsewhere)."""
    renderer = Renderer(load_scenario("paper-site"))
    got = region_growing(polarity="bright").find(renderer.frame(0))
    truth = renderer.rails(0)
    if got is not None:
        v = np.arange(max(got.top_row, truth.top_row), min(got.bottom_row, truth.bottom_row))
        gl, gr = got.u_at(v)
        tl, tr = truth.u_at(v)
        assert np.nanmean(np.abs(gl - tl)) > 1.0 or np.nanmean(np.abs(gr - tr)) > 1.0


@pytest.mark.e2e
@pytest.mark.parametrize("scenario", ["paper-site", "night-noisy"])
def test_hough_on_straight_scenarios(scenario, score):
    finder = get_registry().get("rails", "hough").build(HoughParams())
    frames = SEQUENCE[:6] + SEQUENCE[-8:]
    result = score(finder, Renderer(load_scenario(scenario)), frames)
    assert_meets_goal(result, 0.7)


@pytest.mark.e2e
def test_region_growing_puts_far_people_on_a_curving_climbing_track():
    """approach-hilly (a 12 km curve and a 1 % climb, seen from 2.4 m up): beyond 300-400 m
    the track turns flatter than 4 px per row, and people stand on it at 600-1200 m. The
    found rails follow the inner rail where it turns back on itself, and the track model on
    the rails' own plane carries them to the people: their true feet are on the track in
    at least 85 % of the frames (the first 12 s, without a calibration), those 4 m or more
    beside it in none."""
    renderer = Renderer(load_scenario("approach-hilly").with_overrides(duration_s=12))
    finder = region_growing(calibration=None)
    on = on_hit = beside = beside_hit = 0
    reach = []
    for i in range(0, renderer.frame_count, 6):
        rails = finder.find(renderer.frame(i))
        assert rails is not None
        reach.append(renderer.backproject([[float(np.mean(rails.u_at(rails.found_top_row))), rails.found_top_row]], index=i)[0][1])
        people = [t for t in renderer.truth(i) if t.label == "person" and not t.occluded]
        foot = np.array([t.foot for t in people])
        inside = rails.contains(foot[:, 0], foot[:, 1])
        lateral = np.abs([t.lateral_m for t in people])
        far_on = (lateral <= renderer.track.gauge_m / 2) & (np.array([t.distance_m for t in people]) > 600)
        on, on_hit = on + int(far_on.sum()), on_hit + int((far_on & inside).sum())
        beside, beside_hit = beside + int((lateral >= 4).sum()), beside_hit + int(((lateral >= 4) & inside).sum())
    assert on >= 50 and beside >= 100
    assert on_hit >= 0.85 * on, (on_hit, on)  # main before this change: none
    assert beside_hit == 0, (beside_hit, beside)
    assert np.median(reach) >= 255.0  # found, not extrapolated (main before: 249 m)


@pytest.mark.e2e
def test_extrapolation_stops_where_the_track_changes_shape():
    """curved: the curve (R 2000 m) starts at 100 m, within the found rails. A model fitted
    over the straight and the curved part goes straight on where the track turns; it is
    believed only as far as the model fitted near the top of the found rails agrees (within
    0.75 gauges), and the extrapolated track stays within 1.5 gauges of the true one (the
    on-track test's half width is about 1.06 gauges; before this check, up to 2.2)."""
    renderer = Renderer(load_scenario("curved"))
    finder = region_growing()
    for i in range(0, 24, 4):
        rails = finder.find(renderer.frame(i))
        beyond = rails.extrapolated_part()
        if beyond is None:
            continue
        v = beyond[0][:, 1]
        tl, tr = renderer.rails(i).u_at(v)
        err = np.maximum(np.abs(beyond[0][:, 0] - tl), np.abs(beyond[1][:, 0] - tr))
        known = np.isfinite(err)
        assert np.all(err[known] <= 1.5 * (tr - tl)[known]), (i, float(np.nanmax(err)))


@pytest.mark.e2e
def test_far_gauge_holds_after_the_camera_pitched():
    """Frame 253 of `approach` is pitched 3.5 px from frame 252, the finder's prediction: the
    far rails' gauge is measured, not pulled towards the last frame's rails (before the far
    rows were searched again on the rails, 1.3 % off on average; on a fresh start 0.3 %)."""
    r = Renderer(load_scenario("approach"))
    finder = region_growing()
    finder.find(r.frame(252, people=False))
    found, truth = finder.find(r.frame(253, people=False)).found(), r.rails(253)
    v = np.arange(np.ceil(found.top_row), 250.0)
    true_gauge = truth.gauge_px(v)
    far = (true_gauge >= 6) & (true_gauge < 20)  # 230-750 m
    error = np.abs(found.gauge_px(v[far]) / true_gauge[far] - 1)
    assert np.isfinite(error).mean() > 0.9 and np.nanmean(error) < 0.006
