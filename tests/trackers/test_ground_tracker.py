"""The ``ground`` tracker through its stage interface: update per frame, finish at the end."""

from __future__ import annotations

import numpy as np
import pytest

from support_trackers import build_tracker, frame_result
from fuzzyh_batch.errors import StageError
from fuzzyh_batch.types import RecordingInfo


def run(tracker, frames):
    """Track ids per frame (lists) for a list of per-frame people lists."""
    return [tracker.update(frame_result(i, people)).tolist() for i, people in enumerate(frames)]


def test_a_track_gets_its_id_on_the_third_hit_and_a_one_frame_blip_none(calibration_file):
    tracker = build_tracker(calibration=calibration_file)
    frames = [[(0.0, 600.0)]] * 5
    frames[1] = [(0.0, 600.0), (-6.0, 450.0)]  # a hot spot seen once
    ids = run(tracker, frames)
    assert ids == [[-1], [-1, -1], [1], [1], [1]]
    tracks = tracker.finish()
    assert [t.id for t in tracks] == [1]
    # the hits before confirmation belong to the track too: it was first seen at frame 0
    assert tracks.tracks[0].frame.tolist() == [0, 1, 2, 3, 4]


def test_a_person_walking_behind_a_nearer_one_keeps_their_id(calibration_file):
    """B stands at 650 m; A walks across the track at 600 m, in front of B, hiding B while
    their boxes overlap (the detector then sees only A)."""
    fps = 30.0
    frames = []
    for i in range(150):
        a = (-3.0 + 1.5 * i / fps, 600.0)  # 1.5 m/s across
        b = (0.0, 650.0)
        hidden = abs(a[0] * 650.0 / 600.0 - b[0]) < 0.6  # the boxes overlap in the image
        frames.append([a, None if hidden else b])
    assert sum(f[1] is None for f in frames) > 10
    tracker = build_tracker(calibration=calibration_file)
    rng = np.random.default_rng(1)
    ids = [tracker.update(frame_result(i, f, fps=fps, rng=rng)).tolist() for i, f in enumerate(frames)]
    a_ids = {row[0] for row in ids[3:]}
    b_ids = {row[1] for row, f in zip(ids[3:], frames[3:]) if f[1] is not None}
    assert len(a_ids) == 1 and len(b_ids) == 1 and a_ids != b_ids


def test_two_far_people_keep_their_ids_while_the_camera_pitches(calibration_file):
    """At 900 m a pixel of foot row is about 50 m: the whole image jumping by up to 2 px a
    frame moves both far people by ~100 m, yet each keeps one id (the gate is in metres with
    the foot row's uncertainty, not in IoU of 5-px boxes)."""
    rng = np.random.default_rng(3)
    tracker = build_tracker(calibration=calibration_file)
    ids = []
    for i in range(120):
        people = [(-1.0, 900.0 - 0.5 * i / 30.0), (1.5, 870.0)]
        ids.append(tracker.update(frame_result(i, people, row_jitter_px=rng.uniform(-2, 2), rng=rng)).tolist())
    assert {row[0] for row in ids[3:]} == {1} and {row[1] for row in ids[3:]} == {2}


@pytest.mark.parametrize(("gap_frames", "same"), [(45, True), (90, False)])
def test_a_track_is_kept_through_an_occlusion_up_to_max_age(calibration_file, gap_frames, same):
    tracker = build_tracker(calibration=calibration_file, max_age_s=2.0)
    frames = [[(0.5, 700.0)]] * 10 + [[]] * gap_frames + [[(0.5, 700.0)]] * 5  # 1.5 s or 3 s unseen at 30 fps
    ids = run(tracker, frames)
    before, after = ids[9][0], ids[-1][0]
    assert (before == after) is same


def test_without_a_calibration_it_tracks_in_pixels():
    tracker = build_tracker()
    ids = run(tracker, [[(-2.0, 500.0), (2.0, 520.0)]] * 6)
    assert ids[-1] == [1, 2] and len(tracker.finish()) == 2


def test_labels_are_not_mixed(calibration_file):
    from fuzzyh_batch.types import Detections

    tracker = build_tracker(calibration=calibration_file)
    ids = []
    for i in range(6):
        result = frame_result(i, [(0.0, 600.0)])
        # the same place, alternately a person and a car: a track for each, neither takes the other
        label = "person" if i % 2 == 0 else "car"
        result.detections = Detections(result.detections.xyxy, label=[label])
        ids.append(tracker.update(result).tolist())
    assert ids[4] == [1] and ids[5] == [2]  # each confirmed on its own third hit
    assert {t.label for t in tracker.finish()} == {"person", "car"}


def test_an_unknown_closing_speed_estimator_is_a_one_line_error(calibration_file):
    from fuzzyh_batch.plugins import get_registry

    spec = get_registry().get("tracker", "ground")
    tracker = spec.build(spec.params.model_validate({"calibration": calibration_file, "closing_speed_from": "nope"}))
    with pytest.raises(StageError, match=r"tracker \(ground\): key 'closing_speed_from': 'nope'"):
        tracker.open(RecordingInfo("r", None, "p", ["fuzzyh"], "ground"))


def test_a_second_box_on_a_tracked_person_starts_no_track(calibration_file):
    """A hot-spot detector sometimes boxes a far person's head apart from the legs: the head
    box lies on the same line of sight, farther along the track; it must not become a track."""
    from fuzzyh_batch.types import Detections, DistanceEstimates

    tracker = build_tracker(calibration=calibration_file)
    for i in range(40):
        result = frame_result(i, [(0.0, 900.0)])
        if i >= 5 and i % 2:  # from frame 5 on, every other frame: legs and head apart
            x1, y1, x2, y2 = result.detections.xyxy[0]
            middle = (y1 + y2) / 2
            result.detections = Detections([[x1, middle, x2, y2], [x1, y1, x2, middle - 0.5]], label=["person"] * 2)
            result.estimates = {"exact": DistanceEstimates("exact", [900.0, 1400.0])}
        ids = tracker.update(result).tolist()
        assert ids[0] == (1 if i >= 2 else -1) and all(k == -1 for k in ids[1:])
    assert len(tracker.finish()) == 1


def test_a_box_at_or_above_the_horizon_starts_no_track_and_leaves_the_others_alone(calibration_file):
    """A hot spot in the sky (its foot point on or above the horizon has no ground position):
    never a track, never an error, and the person in view keeps their id."""
    from fuzzyh_batch.types import Detections, DistanceEstimates

    tracker = build_tracker(calibration=calibration_file)
    person = frame_result(0, [(0.0, 700.0)]).detections.xyxy[0]
    # the horizon row at the person's column: where the third row of H^-1 (u, v, 1) vanishes
    g, h, i = tracker.matrix.H_inv[2]
    u = (person[0] + person[2]) / 2
    on_horizon = -(g * u + i) / h
    ids = []
    for k in range(8):
        result = frame_result(k, [(0.0, 700.0)])
        sky = [[u - 1.0, on_horizon - 34.0, u + 1.0, on_horizon - 30.0], [u - 1.0, on_horizon - 4.0, u + 1.0, on_horizon]]
        result.detections = Detections(np.vstack([result.detections.xyxy, sky]), label=["person"] * 3)
        result.estimates = {"exact": DistanceEstimates("exact", [700.0, np.nan, np.nan])}
        ids.append(tracker.update(result).tolist())
    assert ids[2:] == [[1, -1, -1]] * 6
    assert [t.id for t in tracker.finish()] == [1]
