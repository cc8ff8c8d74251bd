"""Long range: which crops are looked at, and how their boxes come back to the frame."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from fuzzyh_batch.calibration.marks import RailMark, RailMarks
from fuzzyh_batch.detectors.boxes import merge, to_frame
from fuzzyh_batch.detectors.hotspot import HotspotDetector, HotspotParams
from fuzzyh_batch.detectors.longrange import LongRange, LongRangeParams, tile_grid
from fuzzyh_batch.detectors.track import TrackProfile
from fuzzyh_batch.types import Detections, Frame, Rails

# A straight track: rails meet at the vanishing point (320, 100); the gauge grows 0.2 px a row.
RAILS = Rails(left=[(310, 150), (280, 300)], right=[(330, 150), (360, 300)])


def test_track_profile_extends_the_rails_straight():
    profile = TrackProfile(RAILS)
    np.testing.assert_allclose(profile.gauge_px([100, 150, 200, 300, 400]), [0, 20, 40, 80, 120])
    np.testing.assert_allclose(profile.gauge_px(50), 0)  # above the horizon
    np.testing.assert_allclose(profile.height_px(200, 1.435), 40)


def test_rails_crop_spans_the_far_track_with_margins():
    lr = LongRange(LongRangeParams(mode="rails", max_gauge_px=24, min_gauge_px=2, margin_m=4, headroom_m=2.5, min_crop_px=8))
    (x0, y0, x1, y1), = lr.regions((480, 640), RAILS)
    # gauge 2 px at row 105, 24 px at row 160 (rails extended above row 150).
    assert y1 == 161
    assert x0 == pytest.approx(320 - 12 - 4 * 24 / 1.435, abs=1)  # left rail at row 160 minus 4 m
    assert x1 == pytest.approx(320 + 12 + 4 * 24 / 1.435, abs=1)
    assert y0 == pytest.approx(105 - 2.5 * 2 / 1.435, abs=1)
    assert lr.regions((480, 640), None) == []  # no rails yet and no calibration: nothing


def test_rails_mode_falls_back_to_the_calibration_marks(tmp_path):
    marks = RailMarks(
        image_size=(640, 480),
        marks=[RailMark(distance_m=950, left=(316, 120), right=(324, 120)), RailMark(distance_m=400, left=(310, 150), right=(330, 150))],
    )
    path = tmp_path / "marks.yaml"
    marks.save(path)
    from_marks = LongRange(LongRangeParams(mode="rails", calibration=path)).regions((480, 640), None)
    calibration = LongRange(LongRangeParams(mode="calibration", calibration=path)).regions((480, 640), RAILS)
    assert len(from_marks) == 1 and from_marks == calibration


def test_tiles_cover_the_band_with_overlap():
    tiles = tile_grid(640, 480, (3, 2), 0.25, (0.0, 0.5))
    assert len(tiles) == 6
    xs = sorted({(t[0], t[2]) for t in tiles})
    ys = sorted({(t[1], t[3]) for t in tiles})
    assert xs[0][0] == 0 and xs[-1][1] == 640 and ys[0][0] == 0 and ys[-1][1] == 240
    assert all(a[1] > b[0] for a, b in zip(xs, xs[1:]))  # neighbours overlap
    with pytest.raises(ValidationError):
        LongRangeParams(mode="tiles", tile_band=(0.6, 0.2))


def test_crop_boxes_map_back_to_frame_pixels():
    # Pixel centres at integers: crop pixel 0 of a crop at x0 = 100 enlarged 4x spans
    # frame x 99.5..99.75, i.e. crop box edge -0.5 is frame 99.5.
    np.testing.assert_allclose(to_frame(np.array([[-0.5, -0.5, 39.5, 19.5]]), (100.0, 50.0), 4.0), [[99.5, 49.5, 109.5, 54.5]])


def test_merge_keeps_the_best_of_duplicates_per_label():
    a = Detections([[0, 0, 10, 20], [50, 50, 60, 70]], [0.9, 0.8], ["person", "person"])
    b = Detections([[1, 0, 10, 20], [0, 0, 10, 20]], [0.95, 0.7], ["person", "car"])
    out = merge([a, b], 0.5)
    assert sorted(zip(out.label, out.score)) == [("car", 0.7), ("person", 0.8), ("person", 0.95)]


def _tiny_people_frame():
    rng = np.random.default_rng(5)
    img = rng.normal(60, 1.5, (480, 640))
    img[110:115, 318:320] += 60  # 5 px tall, 2 px wide: under the 6 px the detector accepts
    img[200:214, 100:105] += 60  # 14 px tall: found on the full frame too
    return Frame("t", 0, 0, np.clip(img, 0, 255).astype(np.uint8))


def test_hotspot_long_range_finds_a_person_too_small_for_the_full_frame():
    params = dict(min_height_px=6, min_area_px=8)
    frame = _tiny_people_frame()
    plain = HotspotDetector(HotspotParams(**params)).detect(frame, RAILS)
    closer = HotspotDetector(HotspotParams(**params, long_range={"mode": "rails", "scale": 3})).detect(frame, RAILS)
    assert len(plain) == 1
    np.testing.assert_allclose(plain.xyxy[0], [99.5, 199.5, 104.5, 213.5], atol=0.1)  # the foot row to a tenth of a pixel in noise
    assert len(closer) == 2
    tiny = closer[int(np.argmax(closer.xyxy[:, 0]))]
    np.testing.assert_allclose([tiny.x1, tiny.y1, tiny.x2, tiny.y2], [317.5, 109.5, 319.5, 114.5], atol=0.35)
