"""hotspot beyond far, uniform people: real FLIR photos, people 10-300 px tall as one detection
each, warm clutter rejected by shape, and the foot row unbiased on a rendered clip."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from fuzzyh_batch.detectors.hotspot import HotspotDetector, HotspotParams
from fuzzyh_batch.detectors.hotspot.levels import assemble_fragments, merge_levels
from fuzzyh_batch.detectors.scoring import foot_row_errors, photo_variant, score_labelled
from fuzzyh_batch.report.matching import iou_matrix
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.types import Detections, Frame

THERMAL = Path(__file__).parents[1] / "data" / "thermal"
TRUTH = yaml.safe_load((THERMAL / "people_boxes.yaml").read_text())


def _photo_score(name: str, scale: float = 1.0, mirrored: bool = False):
    people = TRUTH[name]
    image, truth = photo_variant(cv2.imread(str(THERMAL / name)), [p["box"] for p in people], scale, mirrored)
    dets = HotspotDetector(HotspotParams()).detect(Frame(name, 0, 0, image), None)
    return score_labelled(truth, np.array([p["visible"] >= 0.5 for p in people]), dets.xyxy), dets


def test_street_photo_both_people_found_and_nothing_else():
    # A false-colour FLIR photo (rainbow HC) of two people 54-57 px tall in front of a lit
    # house front; the frame also holds the camera's colour scale and logo.
    score, dets = _photo_score("street_two_people_flir.jpg")
    assert score.found == score.required == 2, dets.xyxy.round(1)
    assert score.false <= 1, dets.xyxy.round(1)


@pytest.mark.parametrize(
    "scale, mirrored", [(0.7, False), (0.8, False), (0.9, False), (1.1, False), (1.25, False), (1.5, False), (1.1, True), (1.0, True)]
)
def test_street_photo_taken_nearer_farther_or_mirrored(scale, mirrored):
    # The same people 38-82 px tall: lit windows and the colour scale stay rejected as
    # rectangles (the head-width test's medians); the arms touching, each person's head goes
    # with the body in whose columns it is; cooler coat bands cut neither person in two.
    score, dets = _photo_score("street_two_people_flir.jpg", scale, mirrored)
    assert score.found == score.required == 2, dets.xyxy.round(1)
    assert score.false <= 1, dets.xyxy.round(1)


@pytest.mark.parametrize("name", ["street_two_people_flir.jpg", "lab_people_flir.jpg"])
def test_a_mirrored_photo_gives_the_mirrored_detections(name):
    # Every step is the same in both directions: the colour decoding's fill, the noise and
    # range samples, the blobs' splits. So the result does not hang on which way the scene faces.
    photo = cv2.imread(str(THERMAL / name))
    dets = HotspotDetector(HotspotParams()).detect(Frame(name, 0, 0, photo), None).xyxy
    mirrored = HotspotDetector(HotspotParams()).detect(Frame(name, 0, 0, np.ascontiguousarray(photo[:, ::-1])), None).xyxy
    mirrored[:, [0, 2]] = photo.shape[1] - 1 - mirrored[:, [2, 0]]
    assert len(dets) == len(mirrored)
    np.testing.assert_allclose(np.sort(mirrored, axis=0), np.sort(dets, axis=0), atol=0.01)


def test_lab_photo_the_half_visible_person_is_found():
    # A crowd (FLIR i60, rainbow): five people touching each other behind a bench, only the
    # left one at least half visible (head to knees, 198 px). The levels see heads, an arm
    # and legs under the bench; the crowd level puts him together.
    score, dets = _photo_score("lab_people_flir.jpg")
    assert score.found == score.required and score.false <= 1, (score, dets.xyxy.round(1))


def _person(img, x, bottom, height, face, body, legs):
    """A person-like warm shape, feet at row ``bottom``: head (the warmest), shoulders and
    arms, a body, and legs split by a cooler gap, each part at its own contrast."""
    w = height * 0.29
    rows = lambda a, b: slice(int(round(bottom - b * height)), int(round(bottom - a * height)))  # noqa: E731
    cols = lambda a, b: slice(int(round(x + a * w)), int(round(x + b * w)))  # noqa: E731
    img[rows(0.0, 0.48), cols(-0.30, -0.03)] += legs
    img[rows(0.0, 0.48), cols(0.03, 0.30)] += legs
    img[rows(0.44, 0.82), cols(-0.36, 0.36)] += body
    img[rows(0.42, 0.80), cols(-0.50, -0.38)] += body
    img[rows(0.42, 0.80), cols(0.38, 0.50)] += body
    img[rows(0.87, 1.0), cols(-0.16, 0.16)] += face
    img[rows(0.82, 0.87), cols(-0.08, 0.08)] += face


def test_people_ten_to_three_hundred_pixels_tall_are_one_detection_each():
    rng = np.random.default_rng(3)
    img = rng.normal(50, 2.0, (480, 640))
    img[:60] -= 25  # a cold sky: the frame's grey range
    heights = {40: 12, 120: 40, 230: 120, 430: 300}  # column -> height; feet at row 450
    for x, height in heights.items():
        # The near people's legs far cooler than the face; a far one's blurred to one warmth.
        _person(img, x, 450, height, face=110, body=80, legs=45 if height > 30 else 80)
    image = cv2.GaussianBlur(np.clip(img, 0, 255).astype(np.uint8), (0, 0), 0.7)
    dets = HotspotDetector(HotspotParams()).detect(Frame("t", 0, 0, image), None)
    assert len(dets) == len(heights), dets.xyxy.round(1)
    for x, height in heights.items():
        truth = np.array([[x - 0.5 * 0.29 * height, 450 - height, x + 0.5 * 0.29 * height, 450]])
        best = iou_matrix(truth, dets.xyxy).max()
        assert best >= 0.6, (height, dets.xyxy.round(1))


def test_warm_clutter_is_rejected_by_shape():
    rng = np.random.default_rng(4)
    img = rng.normal(50, 2.0, (480, 640))
    img[:60] -= 25
    img[100:108, 100:108] += 90  # a lamp: round
    img[100:130, 200:220] += 60  # a lit window: a rectangle, as wide at the top as below
    img[300:318, 60:110] += 70  # a car's engine: wide and low
    img[150:260, 600:610] += np.linspace(100, 10, 110)[:, None]  # a colour scale, hot at the top
    _person(img, 420, 400, 60, face=100, body=80, legs=60)
    image = np.clip(img, 0, 255).astype(np.uint8)
    dets = HotspotDetector(HotspotParams()).detect(Frame("t", 0, 0, image), None)
    assert len(dets) == 1, dets.xyxy.round(1)
    x1, _, x2, y2 = dets.xyxy[0]
    assert 400 < x1 < x2 < 440 and abs(y2 - 400) < 1.0


def test_finer_levels_replace_the_coarse_box_only_when_they_are_people():
    coarse = Detections([[100, 100, 120, 160]], [0.9], ["person"])
    fragments = Detections([[104, 100, 114, 112], [102, 120, 118, 150]], [0.8, 0.8], ["person", "person"])  # head, torso
    stacked = Detections([[104, 100, 116, 128], [100, 128, 120, 160]], [0.8, 0.8], ["person", "person"])  # one behind the other
    sharper = Detections([[101, 101, 119, 160]], [0.8], ["person"])
    far_away = Detections([[300, 100, 304, 110]], [0.7], ["person"])
    assert merge_levels([fragments, coarse]).xyxy.tolist() == coarse.xyxy.tolist()
    # A head and a body cut apart at a cooler coat band: top to bottom, but the band's rows uncovered.
    cut_at_a_coat = Detections([[104, 100, 114, 112], [102, 122, 118, 160]], [0.8, 0.8], ["person", "person"])
    assert merge_levels([cut_at_a_coat, coarse]).xyxy.tolist() == coarse.xyxy.tolist()
    assert sorted(merge_levels([stacked, coarse]).xyxy.tolist()) == sorted(stacked.xyxy.tolist())
    assert merge_levels([sharper, coarse]).xyxy.tolist() == sharper.xyxy.tolist()
    assert len(merge_levels([Detections.concatenate([fragments, far_away]), coarse])) == 2


def test_people_touching_each_other_in_a_row_are_one_detection_each():
    # Four people 150 px tall whose arms overlap (a body in front hides the one behind: the
    # warmer of the two, no sum). The row of bodies fits the horizontal background line, so
    # the levels see only the heads and shoulders; the crowd level sees each one whole.
    rng = np.random.default_rng(5)
    img = rng.normal(50, 2.0, (480, 640))
    img[:60] -= 25
    people = np.zeros_like(img)
    columns = [120, 160, 200, 240]
    for x in columns:
        one = np.zeros_like(img)
        _person(one, x, 430, 150, face=110, body=80, legs=70)
        people = np.maximum(people, one)
    image = cv2.GaussianBlur(np.clip(img + people, 0, 255).astype(np.uint8), (0, 0), 0.7)
    dets = HotspotDetector(HotspotParams()).detect(Frame("t", 0, 0, image), None)
    truth = np.array([[x - 0.5 * 0.29 * 150, 280, x + 0.5 * 0.29 * 150, 430] for x in columns])
    assert len(dets) == len(columns), dets.xyxy.round(1)
    assert (iou_matrix(truth, dets.xyxy).max(axis=1) >= 0.7).all(), dets.xyxy.round(1)
    alone = HotspotDetector(HotspotParams(crowds=False)).detect(Frame("t", 0, 0, image), None)
    assert (iou_matrix(truth, alone.xyxy).max(axis=1) < 0.5).all()  # what the levels alone see: heads and shoulders


def test_the_crowd_level_replaces_only_fragments():
    crowd = Detections([[100, 100, 140, 300]], [0.5], ["person"])  # a person 200 px tall
    arm_and_head = Detections([[100, 200, 110, 260], [110, 100, 130, 130]], [0.8, 0.8], ["person", "person"])
    person = Detections([[102, 100, 138, 250]], [0.9], ["person"])  # the levels' own person, the ground below left out
    leg_beside = Detections([[150, 260, 160, 290]], [0.7], ["person"])  # head far lower than the person's: a part of someone
    far_beside = Detections([[150, 90, 154, 102]], [0.7], ["person"])  # higher in the image: a person farther away
    assert assemble_fragments(arm_and_head, crowd).xyxy.tolist() == crowd.xyxy.tolist()
    assert assemble_fragments(person, crowd).xyxy.tolist() == person.xyxy.tolist()
    kept = assemble_fragments(Detections.concatenate([arm_and_head, leg_beside, far_beside]), crowd)
    assert sorted(kept.xyxy.tolist()) == sorted(crowd.xyxy.tolist() + far_beside.xyxy.tolist())
    legs_below = Detections([[105, 320, 120, 350]], [0.7], ["person"])  # under a bench, in its columns: its legs
    assert assemble_fragments(Detections.concatenate([arm_and_head, legs_below]), crowd).xyxy.tolist() == [[100, 100, 140, 350]]
    assert assemble_fragments(Detections(), crowd).xyxy.tolist() == crowd.xyxy.tolist()


@pytest.mark.parametrize("name", ["paper-site", "angled-camera"])
def test_the_foot_row_is_unbiased_on_a_rendered_clip(name):
    # People at least 8 px tall whose feet are in view, against the truth's bottom edge
    # (the feet's projection, pixel centres at integers). Whole-scenario figures, and the
    # held-out footage kept out of the tests: benchmarks/bench_detectors.py --foot.
    r = Renderer(load_scenario(name))
    errors = foot_row_errors(r, HotspotDetector(HotspotParams()), np.arange(0, 600, 75))
    assert errors.count >= 30
    assert abs(errors.mean) <= 0.05, errors.error_px.round(3)
    assert errors.rms <= 0.2, errors.error_px.round(3)
