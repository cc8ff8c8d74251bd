"""Rendered pixels: people fit their truth boxes, thin rails keep their sub-pixel width,
frames are reproducible, sensor models behave."""

import numpy as np
import pytest

from fuzzyh_batch.synth import Renderer, load_scenario, shipped_scenarios
from fuzzyh_batch.synth.people import silhouette


def coverage_box(alpha: np.ndarray, r0: int, c0: int):
    """Sub-pixel bounding box of a coverage patch whose pixel (0, 0) is image pixel (r0, c0).

    An edge lies inside its border pixel line: at the side edges, the border column's largest
    coverage is the share of the column covered (the arms are long vertical strips); at the top
    and bottom, the fullest pixel of the border row, relative to the pixel next to it inside
    the body, says how much of the row is covered (head and feet narrower than a pixel)."""
    on = alpha > 0.005
    cols, rows = np.flatnonzero(on.any(axis=0)), np.flatnonzero(on.any(axis=1))
    cmax = alpha.max(axis=0)
    j0, j1, i0, i1 = cols[0], cols[-1], rows[0], rows[-1]
    x1 = c0 + j0 + 0.5 - cmax[j0]
    x2 = c0 + j1 - 0.5 + cmax[j1]
    top, bottom = np.argmax(alpha[i0]), np.argmax(alpha[i1])
    y1 = r0 + i0 + 0.5 - min(alpha[i0, top] / alpha[i0 + 1, top], 1.0)
    y2 = r0 + i1 - 0.5 + min(alpha[i1, bottom] / alpha[i1 - 1, bottom], 1.0)
    return x1, y1, x2, y2


def iou(a, b):
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def person_coverage(r: Renderer, index: int, temperature_c: float) -> np.ndarray:
    """Share of each pixel covered by the (only) person, from a clean 16-bit render with and
    without the person: frame = background + coverage * (person - background)."""
    with_person = r.frame(index).raw.astype(np.float64) / 100.0 - 273.15
    empty = r.frame(index, people=False).raw.astype(np.float64) / 100.0 - 273.15
    return (with_person - empty) / (temperature_c - empty)


def each_person(alone, name, min_height_px):
    """(renderer with only that person, person, frame index, truth) for each person of a
    shipped scenario, at the first and last frame."""
    for person_id in load_scenario(name).person_ids:
        r = alone(name, person_id)
        for index in (0, r.frame_count - 1):
            truth = r.truth(index)
            if truth and truth[0].height_px >= min_height_px and not truth[0].truncated:
                yield r, r.scenario.people[0], index, truth[0]


def zoomed(scn, box, factor):
    """The same scene through a lens ``factor`` times longer, cropped to a window around a
    native box: native point u maps to factor * (u + 0.5) - 0.5 - factor * c0."""
    c0, r0 = int(np.floor(box[0])) - 2, int(np.floor(box[1])) - 2
    c1, r1 = int(np.ceil(box[2])) + 3, int(np.ceil(box[3])) + 3
    cam = scn.camera
    fx, fy = cam.focal
    cx, cy = cam.principal_point
    change = {
        "image_size": [factor * (c1 - c0), factor * (r1 - r0)],
        "fx": fx * factor,
        "fy": fy * factor,
        "cx": factor * (cx + 0.5) - 0.5 - factor * c0,
        "cy": factor * (cy + 0.5) - 0.5 - factor * r0,
    }
    return scn.with_overrides(camera=change), (c0, r0)


@pytest.mark.parametrize("name", shipped_scenarios())
def test_truth_boxes_fit_the_rendered_people(name, alone_person):
    """IoU of each truth box with the box of the pixels the person covers by half or more,
    rendered through an 8x longer lens (so pixels are 1/8 of a native pixel)."""
    factor = 8
    checked = 0
    for r, person, index, truth in each_person(alone_person, name, 6.0):
        zscn, (c0, r0) = zoomed(r.scenario, truth.box, factor)
        zr = Renderer(zscn)
        alpha = person_coverage(zr, index, person.temperature_c)
        rows, cols = np.nonzero(alpha >= 0.5)
        zbox = (cols.min() - 0.5, rows.min() - 0.5, cols.max() + 0.5, rows.max() + 0.5)
        native = tuple((z + 0.5) / factor - 0.5 + o for z, o in zip(zbox, (c0, r0, c0, r0)))
        assert iou(native, truth.box) >= 0.9, (name, person.id, native, truth.box)
        # the longer lens sees the same geometry: its own truth box is the native one, scaled
        ztruth = zr.truth(index)[0].box
        assert tuple((z + 0.5) / factor - 0.5 + o for z, o in zip(ztruth, (c0, r0, c0, r0))) == pytest.approx(truth.box, abs=1e-6)
        checked += 1
    assert checked >= 4


@pytest.mark.parametrize("name", ["paper-site", "hilly", "angled-camera"])
def test_native_pixels_hold_the_person_with_sub_pixel_coverage(name, alone_person):
    """At native resolution: nothing of the person outside its truth box (one pixel of
    slack), its total coverage is its silhouette's area, and where people are 8 px tall or
    more, the box read from the anti-aliased edges matches the truth box."""
    grid = (np.arange(800) + 0.5) / 800
    aa, hh = np.meshgrid(grid - 0.5, grid)
    area_share = silhouette(aa, hh).mean()  # of the W x H rectangle
    for r, person, index, truth in each_person(alone_person, name, 6.0):
        alpha = person_coverage(r, index, person.temperature_c)
        x1, y1, x2, y2 = truth.box
        r0, c0 = int(np.floor(y1 + 0.5)) - 1, int(np.floor(x1 + 0.5)) - 1
        r1, c1 = int(np.floor(y2 + 0.5)) + 2, int(np.floor(x2 + 0.5)) + 2
        outside = np.abs(alpha) > 1e-3
        outside[r0:r1, c0:c1] = False
        assert not outside.any()
        patch = alpha[r0:r1, c0:c1]
        assert patch.max() <= 1.0 + 1e-3 and patch.min() >= -1e-3
        assert patch.sum() == pytest.approx(area_share * (x2 - x1) * (y2 - y1), rel=0.03)
        if truth.height_px >= 8:
            assert iou(coverage_box(patch, r0, c0), truth.box) >= 0.9


def test_far_rails_keep_their_sub_pixel_width(clean_scenario):
    scn = clean_scenario("paper-site", scene={"ground_texture_k": 0.0, "temperatures_c": {"sleepers": 6.5}}, people=[])
    r = Renderer(scn)
    temps = r.frame(0).raw if r.frame(0).raw is not None else None
    assert temps is None  # paper-site is 8-bit: use 16-bit for the measurement
    r = Renderer(scn.with_overrides(camera={"bit_depth": 16}))
    temps = r.frame(0).raw.astype(np.float64) / 100.0 - 273.15
    rails = r.rails(0)
    t = scn.scene.temperatures_c
    fx = scn.camera.fx
    widths = []
    for distance in (300.0, 600.0, 900.0):
        v = r.project([[0.0, distance, 0.0]])[0, 1]
        row = int(round(v))
        ul, _ = rails.u_at(row)
        c = int(round(float(ul)))
        profile = temps[row, c - 6 : c + 7]
        # the rail is colder than its surroundings: its missing heat, in pixels of rail
        base = np.linspace(profile[:2].mean(), profile[-2:].mean(), len(profile))
        deficit = (base - profile).clip(min=0).sum() / (base.mean() - t.rails)
        expected = scn.track.rail_width_m * fx / distance
        widths.append((deficit, expected))
        assert deficit == pytest.approx(expected, rel=0.25), (distance, deficit, expected)
        # and it is spread over the pixels it touches, not a whole dark pixel
        assert (base - profile).max() / (base.mean() - t.rails) < 0.8
    assert widths[-1][0] < 0.5  # 900 m: under half a pixel wide


def test_same_scenario_and_seed_give_byte_identical_frames():
    scn = load_scenario("hilly").with_overrides(duration_s=0.5)
    a, b = Renderer(scn), Renderer(scn)
    for i in (3, 0, 29):
        fa, fb = a.frame(i), b.frame(i)
        assert fa.image.tobytes() == fb.image.tobytes()
        assert fa.raw.tobytes() == fb.raw.tobytes()
        assert fa.timestamp_ns == fb.timestamp_ns
    other = Renderer(scn.with_overrides(seed=scn.seed + 1)).frame(3)
    assert other.raw.tobytes() != a.frame(3).raw.tobytes()


def test_frames_count_and_time_follow_the_scenario():
    r = Renderer(load_scenario("paper-site").with_overrides(duration_s=0.25))
    assert (r.frame_count, r.fps, r.image_size) == (15, 60.0, (640, 480))
    frames = list(r)
    assert [f.index for f in frames] == list(range(15))
    assert frames[6].timestamp_ns == 100_000_000
    assert frames[0].recording == "paper-site"
    assert frames[0].image.dtype == np.uint8 and frames[0].image.shape == (480, 640) and frames[0].raw is None
    with pytest.raises(IndexError):
        r.frame(15)


def test_16_bit_scenarios_give_centikelvin_counts_and_a_display_image(clean_scenario):
    scn = clean_scenario("night-noisy")
    r = Renderer(scn)
    f = r.frame(0)
    assert f.raw.dtype == np.uint16 and f.image.dtype == np.uint8
    t = scn.scene.temperatures_c
    sky = f.raw[2, 320] / 100.0 - 273.15
    assert t.sky_zenith < sky < t.sky_horizon
    # the person at 420 m: the centre of its torso is the person's temperature
    obj = next(o for o in r.truth(0) if o.distance_m == 420)
    torso = f.raw[int(round(obj.box[1] + 0.35 * obj.height_px)), int(round(obj.foot[0]))] / 100.0 - 273.15
    assert torso == pytest.approx(9.0, abs=0.02)
    lo, hi = scn.scene.display_range_c
    assert f.image[int(round(obj.box[1] + 0.35 * obj.height_px)), int(round(obj.foot[0]))] == round((9.0 - lo) / (hi - lo) * 255)


def test_noise_has_the_scenario_s_temporal_sigma():
    scn = load_scenario("night-noisy").with_overrides(duration_s=0.1, camera={"blur_px": 0.0}, people=[])
    r = Renderer(scn)
    a = r.frame(1).raw.astype(np.float64) / 100.0
    b = r.frame(2).raw.astype(np.float64) / 100.0
    diff = (a - b)[:40, :]  # sky: the fixed pattern cancels, temporal noise adds up twice
    assert diff.std() / np.sqrt(2) == pytest.approx(scn.camera.noise_k, rel=0.1)
    fpn = Renderer(scn.with_overrides(camera={"noise_k": 0.0})).frame(0).raw.astype(np.float64) / 100.0
    rows = fpn[:40, :] - fpn[:40, :].mean(axis=1, keepdims=True)
    assert rows.std() == pytest.approx(scn.camera.fixed_pattern_k, rel=0.2)


def test_a_crest_hides_what_lies_behind_it(clean_scenario):
    # up 1 % to 500 m, then down: from 3.5 m the track behind the crest is out of sight
    scn = clean_scenario(
        "paper-site", camera={"bit_depth": 16}, track={"profile": [{"from_m": 0, "grade_pct": 1.0}, {"from_m": 500, "grade_pct": -1.0}]}
    )
    r = Renderer(scn)
    truth = {t.object_id: t for t in r.truth(0)}
    assert set(truth) == {1, 2}  # 400 m in view, 600 m partly, 700-950 m hidden
    assert not truth[1].occluded and truth[2].occluded
    assert truth[2].box[3] - truth[2].box[1] < 0.5 * truth[2].height_px
    for person in scn.people:
        alone = r.with_people([person])
        alpha = person_coverage(alone, 0, person.temperature_c)
        drawn = np.nonzero((alpha > 1e-3).any(axis=1))[0]
        if person.id not in truth:
            assert len(drawn) == 0, person.id
        elif person.id == 2:
            # the drawn part ends at the truth box's cut edge: its last row is covered up to it
            last, y2 = drawn.max(), truth[2].box[3]
            assert last == int(np.floor(y2 + 0.5))
            assert alpha[last].max() == pytest.approx(y2 - (last - 0.5), abs=0.1)
    assert max(m.distance_m for m in r.marks().marks) < 600  # no marks behind the crest


def test_other_people_in_the_same_scene_share_its_background():
    r = Renderer(load_scenario("paper-site").with_overrides(duration_s=0.1))
    one = r.with_people([r.scenario.people[0]])
    assert [t.object_id for t in one.truth(3)] == [1]
    fresh = Renderer(r.scenario.with_overrides(people=[r.scenario.people[0].model_dump()]))
    assert one.frame(3).image.tobytes() == fresh.frame(3).image.tobytes()
    assert r.frame(3).image.tobytes() == Renderer(r.scenario).frame(3).image.tobytes()  # the original is untouched


def test_a_long_run_of_frames_matches_frames_rendered_alone():
    # walkers fill the cache of drawn people until it is refreshed; static ones are reused
    scn = load_scenario("paper-site").with_overrides(duration_s=5.0, camera={"noise_k": 0.0})
    r = Renderer(scn)
    for i in range(300):
        last = r.frame(i)
    assert last.image.tobytes() == Renderer(scn).frame(299).image.tobytes()
