"""The hotspot detector: warm blobs on noisy backgrounds, 8/16-bit, colour, polarity, the
calibration height bound (and its camera pitch), parameter errors, and recall/precision on the synthetic scenarios."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from pydantic import ValidationError

from fuzzyh_batch.calibration.marks import RailMark, RailMarks, load_track_marks
from fuzzyh_batch.detectors.hotspot import HotspotDetector, HotspotParams
from fuzzyh_batch.detectors.track import rails_from_marks
from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.report.matching import iou_matrix
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.types import Frame


def warm_scene(seed: int, dtype=np.uint8, count: int = 10):
    """A sloping, rippled background with noise and upright warm ellipses; their boxes."""
    rng = np.random.default_rng(seed)
    h, w = 480, 640
    img = 40 + 30 * np.linspace(0, 1, h)[:, None] + 5 * np.sin(np.linspace(0, 6, w))[None, :] + rng.normal(0, 2.0, (h, w))
    boxes = []
    while len(boxes) < count:
        ph = rng.uniform(8, 60)
        pw = ph / rng.uniform(2.2, 3.2)
        x, y = rng.uniform(10, w - 10 - pw), rng.uniform(10, h - 10 - ph)
        if any(not (x + pw < b[0] - 6 or x > b[2] + 6 or y + ph < b[1] - 6 or y > b[3] + 6) for b in boxes):
            continue
        blob = np.zeros((h, w), np.float32)
        centre = (int(round((x + pw / 2 - 0.5) * 16)), int(round((y + ph / 2 - 0.5) * 16)))
        cv2.ellipse(blob, centre, (int(pw / 2 * 16), int(ph / 2 * 16)), 0, 0, 360, 1.0, -1, cv2.LINE_AA, 4)
        img += blob * rng.uniform(15, 40)
        boxes.append((x - 0.5, y - 0.5, x + pw - 0.5, y + ph - 0.5))  # pixel centres at integers
    gain = 1 if dtype == np.uint8 else 200
    return np.clip(img * gain, 0, np.iinfo(dtype).max).astype(dtype), np.array(boxes)


def add_person(img, x1, y1, x2, y2, contrast):
    """A warm person-like blob on pixels [y1:y2, x1:x2]: a body the full width and, over the
    top sixth, a head 40 % as wide (blobs 16 px and taller must look like a person; a
    rectangle is a window)."""
    head = max(1, round((y2 - y1) / 6))
    half = max(1, round(0.2 * (x2 - x1)))
    centre = (x1 + x2) // 2
    img[y1 + head : y2, x1:x2] += contrast
    img[y1 : y1 + head, centre - half : centre + half] += contrast


def assert_all_found(dets, boxes, min_iou=0.5):
    assert len(dets) == len(boxes), (dets.xyxy.round(1), boxes.round(1))
    m = iou_matrix(boxes, dets.xyxy)
    assert (m.max(axis=1) >= min_iou).all(), m.max(axis=1)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_finds_every_warm_blob_and_nothing_else(dtype):
    det = HotspotDetector(HotspotParams())
    for seed in range(3):
        image, boxes = warm_scene(seed, dtype)
        dets = det.detect(Frame("t", seed, 0, image), None)
        assert_all_found(dets, boxes)
        assert set(dets.label) == {"person"}
        assert ((dets.score > 0.5) & (dets.score <= 1.0)).all()


def test_colour_frames_and_black_hot_polarity_give_the_same_boxes():
    image, boxes = warm_scene(7)
    grey = HotspotDetector(HotspotParams()).detect(Frame("t", 0, 0, image), None)
    colour = HotspotDetector(HotspotParams()).detect(Frame("t", 0, 0, cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)), None)
    inverted = HotspotDetector(HotspotParams(polarity="black-hot")).detect(Frame("t", 0, 0, 255 - image), None)
    assert_all_found(grey, boxes)
    np.testing.assert_allclose(colour.xyxy, grey.xyxy)
    np.testing.assert_allclose(inverted.xyxy, grey.xyxy)


def test_raw_counts_are_used_when_asked():
    image16, boxes = warm_scene(3, np.uint16)
    flat = np.full(image16.shape, 90, np.uint8)  # the normalised image shows nothing
    frame = Frame("t", 0, 0, flat, raw=image16)
    assert len(HotspotDetector(HotspotParams()).detect(frame, None)) == 0
    assert_all_found(HotspotDetector(HotspotParams(use_raw=True)).detect(frame, None), boxes)


def test_a_blank_frame_has_no_detections():
    rng = np.random.default_rng(0)
    noise = np.clip(rng.normal(80, 2, (480, 640)), 0, 255).astype(np.uint8)
    assert len(HotspotDetector(HotspotParams()).detect(Frame("t", 0, 0, noise), None)) == 0
    assert len(HotspotDetector(HotspotParams()).detect(Frame("t", 0, 0, np.zeros((480, 640), np.uint8)), None)) == 0


def _marks_file(tmp_path):
    # Gauge 1.435 m is 14.35 px at row 200 and 28.7 px at row 300: a 1.75 m person is 17.5 px
    # tall with the feet at row 200 and 35 px at row 300.
    marks = RailMarks(
        image_size=(640, 480),
        gauge_m=1.435,
        marks=[
            RailMark(distance_m=800, left=(312.825, 200), right=(327.175, 200)),
            RailMark(distance_m=400, left=(305.65, 300), right=(334.35, 300)),
        ],
    )
    path = tmp_path / "marks.yaml"
    marks.save(path)
    return path


def _blob_image(boxes):
    rng = np.random.default_rng(1)
    img = rng.normal(60, 2, (480, 640))
    for x1, y1, x2, y2 in boxes:
        add_person(img, x1, y1, x2, y2, 40)
    return np.clip(img, 0, 255).astype(np.uint8)


def test_people_side_by_side_and_one_behind_the_other_are_split():
    rng = np.random.default_rng(2)
    img = rng.normal(60, 1.5, (480, 640))
    # side by side, one cooler column between them (contrast 40 -> 15)
    add_person(img, 200, 100, 209, 130, 40)
    add_person(img, 210, 100, 219, 130, 40)
    img[105:130, 209] += 15
    # one behind the other: the far one's feet on the near one's head (which goes with the near one)
    add_person(img, 300, 250, 306, 270, 40)  # far person
    img[270:273, 302:304] += 40  # near person's head
    img[273:274, 302:304] += 40  # neck
    img[274:300, 298:308] += 40  # near person's body
    dets = HotspotDetector(HotspotParams()).detect(Frame("t", 0, 0, np.clip(img, 0, 255).astype(np.uint8)), None)
    boxes = dets.xyxy[np.lexsort((dets.xyxy[:, 1], dets.xyxy[:, 0]))]
    np.testing.assert_allclose(
        boxes,
        [[199.5, 99.5, 208.5, 129.5], [209.5, 99.5, 218.5, 129.5], [297.5, 269.5, 307.5, 299.5], [299.5, 249.5, 305.5, 269.5]],
        atol=1.0,
    )


def test_calibration_cuts_a_blob_too_tall_for_one_person(tmp_path):
    # Two people one behind the other with no narrow row between them: the far one's legs
    # are as wide as the near one's head and shoulders. Feet at row 300: 35 px per person.
    img = np.random.default_rng(4).normal(60, 1.5, (480, 640))
    img[:150] -= 30  # a cold sky gives the frame its grey range
    add_person(img, 300, 248, 306, 266, 40)  # far person (feet at row 265, 17.5 px expected there)
    img[266:301, 299:307] += 40  # near person, 35 px tall (the far one's legs are as wide as its head)
    image = np.clip(img, 0, 255).astype(np.uint8)
    plain = HotspotDetector(HotspotParams()).detect(Frame("t", 0, 0, image), None)
    bounded = HotspotDetector(HotspotParams(calibration=_marks_file(tmp_path))).detect(Frame("t", 0, 0, image), None)
    assert len(plain) == 1
    boxes = bounded.xyxy[np.argsort(bounded.xyxy[:, 1])]
    np.testing.assert_allclose(boxes, [[299.5, 247.5, 305.5, 265.5], [298.5, 265.5, 306.5, 300.5]], atol=1.0)


@pytest.mark.xfail(
    strict=True,
    reason="known limit: judging such rows by the whole blob lost far people stacked on near heads "
    "(held-out paper-site f 4200 px: people under 8 px 106 -> 70 of 201), so the stacked split does not; see docs/detectors.md",
)
def test_a_coat_cooler_than_the_extent_level_does_not_cut_a_person_in_two():
    # A warm face, a coat under half its contrast, warm hands and waist, cooler legs: the
    # pixels above the extent level fall apart across the coat, but the blob is as wide
    # there as above and below: one person, not a head and a "person" below it.
    img = np.random.default_rng(7).normal(60, 1.0, (480, 640))
    img[:150] -= 30
    img[200:209, 301:306] += 60  # head
    img[209:219, 298:309] += 20  # coat
    img[213, 303] += 40  # a speck above the extent level in it, joined to neither part
    img[219:236, 298:309] += 45  # waist and hands
    img[236:255, 299:308] += 20  # legs
    image = np.clip(img, 0, 255).astype(np.uint8)
    dets = HotspotDetector(HotspotParams()).detect(Frame("t", 0, 0, image), None)
    np.testing.assert_allclose(dets.xyxy, [[297.5, 199.5, 307.5, 254.5]], atol=0.6)


def test_calibration_keeps_a_person_with_cooler_narrower_legs_whole(tmp_path):
    # Legs at about the extent level leave a narrow row just below the body; what lies below
    # it is far shorter than a person standing there (17.5 px with the feet at row 200):
    # legs, not a nearer person, so the box reaches the feet. Without calibration the row
    # is no cut either: less lies below it than above, and a nearer person is no shorter.
    img = np.random.default_rng(5).normal(60, 0.5, (480, 640))
    img[:150] -= 30
    add_person(img, 300, 183, 305, 193, 40)  # head and body
    img[193:201, 301:304] += 24  # legs, feet at row 200
    img[194, [301, 303]] -= 6  # only the middle column reaches the extent level in this row
    image = np.clip(img, 0, 255).astype(np.uint8)
    plain = HotspotDetector(HotspotParams()).detect(Frame("t", 0, 0, image), None)
    bounded = HotspotDetector(HotspotParams(calibration=_marks_file(tmp_path))).detect(Frame("t", 0, 0, image), None)
    for dets in (plain, bounded):
        assert len(dets) == 1
        np.testing.assert_allclose(dets.xyxy[0], [299.5, 182.5, 304.5, 200.5], atol=0.1)


@pytest.mark.parametrize("leg_contrast", [40, 18])
def test_calibration_still_splits_people_one_behind_the_other(tmp_path, leg_contrast):
    # The far person's feet on the near one's head. The near one is a whole person below the
    # narrow row, also when its legs are cooler than the extent level (they still belong to its blob).
    img = np.random.default_rng(2).normal(60, 1.5, (480, 640))
    img[:150] -= 30
    add_person(img, 300, 248, 306, 266, 40)  # far person, feet at row 265
    img[266:270, 302:304] += 40  # near person's head and neck
    img[270:286, 298:308] += 40  # body
    img[286:301, 299:307] += leg_contrast  # legs, feet at row 300 (35 px expected)
    image = np.clip(img, 0, 255).astype(np.uint8)
    dets = HotspotDetector(HotspotParams(calibration=_marks_file(tmp_path))).detect(Frame("t", 0, 0, image), None)
    boxes = dets.xyxy[np.argsort(dets.xyxy[:, 1])]
    np.testing.assert_allclose(boxes, [[299.5, 247.5, 305.5, 265.5], [297.5, 265.5, 307.5, 300.5]], atol=0.1)


def test_the_foot_row_is_found_to_a_fraction_of_a_pixel():
    # A blob whose bottom edge is at row 240.8 (pixel centres at integers): row 240 is 80 %
    # covered, as the feet of a far person cover a row in part.
    img = np.random.default_rng(6).normal(60, 0.5, (480, 640))
    img[:150] -= 30
    add_person(img, 300, 220, 305, 240, 50)
    img[240, 300:305] += 0.8 * 50
    dets = HotspotDetector(HotspotParams()).detect(Frame("t", 0, 0, img.astype(np.float32)), None)
    assert len(dets) == 1
    assert dets.xyxy[0, 3] == pytest.approx(239.5 + 0.8, abs=0.05)
    np.testing.assert_allclose(dets.foot_points[0], [302.0, 240.3], atol=0.05)


def test_the_box_reaches_the_feet_through_leg_rows_under_the_extent_level():
    # A small person whose lower legs are just under half its peak contrast: the box is taken
    # down through them (rows nearly as warm as its bottom row in its columns) to the feet.
    img = np.random.default_rng(6).normal(60, 0.5, (480, 640))
    img[:150] -= 30
    add_person(img, 300, 220, 304, 230, 50)  # head and body
    img[230:232, 301:303] += 27  # upper legs, above the extent level
    img[232:234, 301:303] += 23  # lower legs, under it; feet at row 233
    dets = HotspotDetector(HotspotParams()).detect(Frame("t", 0, 0, img.astype(np.float32)), None)
    assert len(dets) == 1
    np.testing.assert_allclose(dets.xyxy[0], [299.5, 219.5, 303.5, 233.5], atol=0.15)


def test_noise_below_the_feet_does_not_lead_the_box_on():
    # Warm noise pixels in the blob's fringe under the feet are no leg rows.
    img = np.random.default_rng(7).normal(60, 0.5, (480, 640))
    img[:150] -= 30
    add_person(img, 300, 220, 304, 234, 50)
    img[234:236, 300] += 22  # warm pixels (under the extent level) under one corner
    dets = HotspotDetector(HotspotParams()).detect(Frame("t", 0, 0, img.astype(np.float32)), None)
    assert len(dets) == 1
    assert dets.xyxy[0, 3] == pytest.approx(233.5, abs=0.15)


def test_calibration_drops_blobs_of_the_wrong_height_for_their_row(tmp_path):
    right = (100, 183, 107, 201)  # 18 px tall, feet at row 200: a person there
    too_tall = (400, 148, 412, 201)  # 53 px tall at the same row: three times a person
    image = _blob_image([right, too_tall])
    plain = HotspotDetector(HotspotParams()).detect(Frame("t", 0, 0, image), None)
    bounded = HotspotDetector(HotspotParams(calibration=_marks_file(tmp_path))).detect(Frame("t", 0, 0, image), None)
    assert len(plain) == 2
    assert len(bounded) == 1
    np.testing.assert_allclose(bounded.xyxy[0], [99.5, 182.5, 106.5, 200.5], atol=0.05)  # bottom to a fraction of a pixel


def test_calibration_file_may_be_a_calibration_with_matrices(tmp_path):
    import yaml

    data = yaml.safe_load(_marks_file(tmp_path).read_text())
    data["matrices"] = {"H400-800": {"h": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "range_m": [400, 800]}}
    path = tmp_path / "calibration.yaml"
    path.write_text(yaml.safe_dump(data))
    det = HotspotDetector(HotspotParams(calibration=path))
    np.testing.assert_allclose(det.profile.height_px([200.0, 300.0], 1.75), [17.5, 35.0])


def test_parameter_errors_are_clear(tmp_path):
    with pytest.raises(ValidationError, match="grow_sigma must not exceed threshold_sigma"):
        HotspotParams(threshold_sigma=2.0, grow_sigma=3.0)
    with pytest.raises(ValidationError, match="file not found"):
        HotspotParams(calibration=tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("image_size: [640, 480]\nmarks: []\n")
    with pytest.raises(ValidationError, match="at least two rail marks"):
        HotspotParams(calibration=bad)
    with pytest.raises(ValidationError, match="long_range.calibration is required"):
        HotspotParams(long_range={"mode": "calibration"})
    with pytest.raises(ValidationError, match="extra"):
        HotspotParams(treshold_sigma=3)


def test_registered_and_built_from_pipeline_parameters(tmp_path):
    spec = get_registry().get("detector", "hotspot")
    params = spec.params.model_validate({"threshold_sigma": 6, "calibration": "marks.yaml"}, context={"base_dir": _marks_file(tmp_path).parent})
    detector = spec.build(params)
    assert detector.params.calibration == tmp_path / "marks.yaml"
    image, boxes = warm_scene(2)
    assert len(detector.detect(Frame("t", 0, 0, image), None)) <= len(boxes)


# --- synthetic scenarios ------------------------------------------------------------------

FRAMES = np.linspace(0, 599, 12).astype(int)


@pytest.mark.parametrize("name", ["angled-camera", "hilly", "night-noisy", "curved"])
def test_synthetic_scenarios_recall_and_precision(name, score):
    r = Renderer(load_scenario(name))
    result = score(r, HotspotDetector(HotspotParams()), np.arange(0, 600, 10))
    assert result.hits >= 200
    assert result.recall >= 0.95, result
    assert result.precision >= 0.95, result


@pytest.mark.parametrize("name", ["hilly", "night-noisy"])
def test_synthetic_16_bit_counts(name, score):
    # These scenarios are 16-bit cameras: Frame.raw holds the counts (0.01 K).
    r = Renderer(load_scenario(name))
    assert r.frame(0).raw.dtype == np.uint16
    result = score(r, HotspotDetector(HotspotParams(use_raw=True)), np.arange(0, 600, 20))
    assert result.hits >= 100
    assert result.recall >= 0.95 and result.precision >= 0.95, result


def test_paper_site_recall_and_precision(score, tmp_path):
    # Person 5 walks up to the track at 940 m, passing behind person 2 (600 m) in the image:
    # in a few frames the two touch with no cooler gap between them and hotspot sees one blob.
    # Scored on every 10th frame so that those frames weigh as they do in the recording.
    r = Renderer(load_scenario("paper-site"))
    marks = tmp_path / "marks.yaml"
    r.marks().save(marks)
    frames = np.arange(0, 600, 10)
    plain = score(r, HotspotDetector(HotspotParams()), frames)
    bounded = score(r, HotspotDetector(HotspotParams(calibration=marks)), frames)
    assert plain.hits + plain.misses >= 250
    assert plain.precision >= 0.95 and plain.recall >= 0.95, plain
    assert bounded.precision >= 0.95 and bounded.recall >= 0.95, bounded


@pytest.fixture(scope="module")
def far_site(tmp_path_factory):
    """The paper site seen through a shorter lens: people at 700-950 m are 5-8 px tall."""
    r = Renderer(load_scenario("paper-site").with_overrides(camera={"fx": 3000}))
    path = tmp_path_factory.mktemp("marks") / "marks.yaml"
    r.marks().save(path)
    return r, path


def test_long_range_finds_people_under_eight_pixels(far_site, score):
    r, marks = far_site
    plain = score(r, HotspotDetector(HotspotParams()), FRAMES)
    closer = score(r, HotspotDetector(HotspotParams(long_range={"mode": "calibration", "calibration": marks})), FRAMES)
    rails = score(r, HotspotDetector(HotspotParams(long_range={"mode": "rails"})), FRAMES, rails_hint=True)
    assert plain.small_total >= 20
    assert plain.small_recall < 0.7, plain
    assert closer.small_recall >= max(0.85, plain.small_recall + 0.3), closer
    assert rails.small_recall >= max(0.85, plain.small_recall + 0.3), rails
    # One frame has the crossing person touching another in the crop: two poor boxes.
    assert closer.precision >= 0.9 and rails.precision >= 0.9
    assert closer.recall >= plain.recall


def test_calibration_bound_follows_the_frames_camera_pitch(tmp_path):
    # approach, frame 559: the train's camera has pitched so that the scene stands 9 px higher
    # than calibrated; its five people at 600-900 m are 8-12 px tall, 13-16 px below the
    # horizon, where 9 px of pitch halve the calibration's height. With the frame's offset on
    # the rails hint (as the runner passes it) each is one box of their height, feet to head.
    renderer = Renderer(load_scenario("approach"))
    marks = tmp_path / "marks.yaml"
    renderer.marks().save(marks)
    hint = rails_from_marks(load_track_marks(marks))
    hint.pitch_offset_px = renderer.pitch_offset_px(559)
    assert hint.pitch_offset_px < -8
    dets = HotspotDetector(HotspotParams(calibration=marks)).detect(renderer.frame(559), hint)
    truth = np.array([t.box for t in renderer.truth(559)])
    assert len(dets) == len(truth) == 5
    dets_by_u, truth_by_u = dets.xyxy[np.argsort(dets.xyxy[:, 0])], truth[np.argsort(truth[:, 0])]
    np.testing.assert_allclose(dets_by_u[:, 3], truth_by_u[:, 3], atol=0.5)  # the feet
    heights = lambda b: b[:, 3] - b[:, 1]  # noqa: E731
    np.testing.assert_allclose(heights(dets_by_u), heights(truth_by_u), rtol=0.2)
