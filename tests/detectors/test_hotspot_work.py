"""The hotspot detector's shortcuts give what the plain computation gives: the line openings
by doubling, blobs looked for in a window around the seeds, scratch arrays reused across
frames of different sizes and types."""

from __future__ import annotations

import threading
from pathlib import Path

import cv2
import numpy as np
import pytest

from fuzzyh_batch.detectors.hotspot import HotspotDetector, HotspotParams
from fuzzyh_batch.detectors.hotspot import detector as hotspot_detector
from fuzzyh_batch.detectors.hotspot.detector import _line_opening
from fuzzyh_batch.detectors.hotspot.workspace import Workspace
from fuzzyh_batch.types import Frame

PHOTOS = Path(__file__).parents[1] / "data" / "thermal"

from .test_hotspot import add_person, warm_scene


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize("length, axis", [(31, 1), (81, 0), (3, 0), (65, 1)])
def test_line_opening_is_opencvs_opening_of_the_replicated_image(dtype, length, axis):
    rng = np.random.default_rng(length)
    image = (rng.random((90, 130)) * (250 if dtype == np.uint8 else 60000)).astype(dtype)
    r = length // 2
    pads = (r, r, 0, 0) if axis == 0 else (0, 0, r, r)
    kernel = np.ones((length, 1) if axis == 0 else (1, length), np.uint8)
    expected = cv2.morphologyEx(cv2.copyMakeBorder(image, *pads, cv2.BORDER_REPLICATE), cv2.MORPH_OPEN, kernel)
    expected = expected[r : r + image.shape[0]] if axis == 0 else expected[:, r : r + image.shape[1]]
    work = Workspace()
    for _ in range(2):  # the second time in reused arrays
        np.testing.assert_array_equal(_line_opening(image, length, axis, work, "line"), expected)


def frames_of_mixed_sizes():
    big, _ = warm_scene(1)
    wide16, _ = warm_scene(2, np.uint16)
    small = np.ascontiguousarray(big[100:340, 200:520])
    return [big, small, wide16, big, small, wide16]


def test_a_detector_used_on_frames_of_other_sizes_and_types_finds_what_a_fresh_one_finds():
    reused = HotspotDetector(HotspotParams())
    for i, image in enumerate(frames_of_mixed_sizes()):
        frame = Frame("r", i, 0, image)
        got, fresh = reused.detect(frame, None), HotspotDetector(HotspotParams()).detect(frame, None)
        assert len(got) > 0
        np.testing.assert_array_equal(got.xyxy, fresh.xyxy)
        np.testing.assert_array_equal(got.score, fresh.score)


def test_blobs_reaching_beyond_the_window_around_their_seeds_are_found_whole(monkeypatch):
    """Blobs are labelled in a window around the seeds, widened while a candidate touches its
    edge: a window of one pixel, widened many times, gives the boxes a window of the whole
    image gives."""
    frames = [Frame("r", i, 0, warm_scene(seed)[0]) for i, seed in enumerate((4, 5))]
    frames.append(Frame("r", 2, 0, cv2.imread(str(PHOTOS / "street_two_people_flir.jpg"))))
    labelling = cv2.connectedComponentsWithAlgorithm
    calls = []

    def counted(*args):
        calls.append(1)
        return labelling(*args)

    monkeypatch.setattr(cv2, "connectedComponentsWithAlgorithm", counted)
    found = {}
    for margin in (1, 10_000):
        monkeypatch.setattr(hotspot_detector, "ROI_MARGIN", margin)
        calls.clear()
        found[margin] = [HotspotDetector(HotspotParams()).detect(frame, None) for frame in frames]
        labellings = len(calls)
        if margin == 1:
            widened = labellings
    assert widened > labellings  # the one-pixel windows were widened
    for small, whole in zip(found[1], found[10_000]):
        assert len(whole) > 0
        np.testing.assert_array_equal(small.xyxy, whole.xyxy)
        np.testing.assert_array_equal(small.score, whole.score)


def test_workspace_zeros_are_zero_outside_the_window_written_however_the_last_was_used():
    work = Workspace()
    first = work.zeros("labels", (20, 30), np.int32, (slice(2, 8), slice(5, 9)))
    first[2:8, 5:9] = 7
    again = work.zeros("labels", (20, 30), np.int32, (slice(10, 12), slice(0, 3)))
    assert again is first  # reused, not allocated
    assert not again.any()
    assert work.array("labels", (20, 30), np.int16) is not first  # another type, another array


def test_workspace_keeps_one_cached_object_per_key_and_thread():
    work = Workspace()
    built = []

    def build():
        built.append(object())
        return built[-1]

    first = work.cached(("opening", (4, 5)), build)
    assert work.cached(("opening", (4, 5)), build) is first  # built once, then reused
    assert work.cached(("opening", (6, 5)), build) is not first  # another size, another object
    other_thread = []
    worker = threading.Thread(target=lambda: other_thread.append(work.cached(("opening", (4, 5)), build)))
    worker.start()
    worker.join()
    assert other_thread[0] is not first  # each thread its own (its buffers are written by its frames)
    assert len(built) == 3
