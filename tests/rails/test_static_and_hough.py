"""static: rails through the calibration marks; hough: straight rails through a vanishing
point; both as registered plugins."""

import numpy as np
import pytest
import yaml

from fuzzyh_batch.calibration import RailMark, RailMarks, calibrate
from fuzzyh_batch.errors import CalibrationError, StageError
from fuzzyh_batch.params import BASE_DIR_KEY
from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.rails.hough import HoughParams
from fuzzyh_batch.rails.static import StaticParams
from fuzzyh_batch.types import Frame

MARKS = RailMarks(
    image_size=(640, 480),
    gauge_m=1.435,
    marks=[
        RailMark(distance_m=400, left=(309.26, 201.26), right=(330.74, 201.26)),
        RailMark(distance_m=950, left=(315.52, 155.04), right=(324.48, 155.04)),
        RailMark(distance_m=600, left=(312.0, 180.0), right=(327.5, 180.0)),
    ],
)


def frame(w=640, h=480):
    return Frame("r", 0, 0, np.zeros((h, w), np.uint8))


def static(path, **params):
    spec = get_registry().get("rails", "static")
    return spec.build(spec.params.model_validate({"calibration": str(path), **params}))


def test_registered_rail_finders():
    reg = get_registry()
    assert {"region-growing", "hough", "static"} <= set(reg.names("rails"))
    for name in ("region-growing", "hough", "static"):
        fields = reg.get("rails", name).params.model_fields
        assert "clearance_m" in fields and fields["clearance_m"].description


def test_static_rails_run_through_the_marks_and_on_to_the_bottom(tmp_path):
    path = tmp_path / "marks.yaml"
    MARKS.save(path)
    rails = static(path, clearance_m=0.25).find(frame())
    assert rails.clearance_m == 0.25 and rails.gauge_m == 1.435
    assert rails.top_row == pytest.approx(155.04) and rails.bottom_row == 479
    ul, ur = rails.u_at(np.array([155.04, 180.0, 201.26]))
    np.testing.assert_allclose(ul, [315.52, 312.0, 309.26])
    np.testing.assert_allclose(ur, [324.48, 327.5, 330.74])
    # Below the nearest mark: on along the line of the two nearest marks.
    slope = (309.26 - 312.0) / (201.26 - 180.0)
    assert rails.u_at(479.0)[0] == pytest.approx(309.26 + slope * (479 - 201.26))
    assert not static(path, extend_to_bottom=False).find(frame()).contains(320, 300)


def test_static_reads_a_calibration_file_too(tmp_path):
    path = tmp_path / "calibration.yaml"
    marks = MARKS.model_copy(update={"gauge_m": 1.5})
    calibrate(marks, full_range=(400, 950), ranges=[(400, 600), (600, 950)]).save(path)
    assert "matrices" in yaml.safe_load(path.read_text())
    rails = static(path).find(frame())
    assert rails.gauge_m == 1.5 and rails.top_row == pytest.approx(155.04)


def test_static_errors_are_one_line(tmp_path):
    path = tmp_path / "marks.yaml"
    MARKS.save(path)
    with pytest.raises(StageError, match=r"image_size \[640, 480\].*320x240"):
        static(path).find(frame(320, 240))
    bad = tmp_path / "bad.yaml"
    bad.write_text("image_size: [640, 480]\nmarks: []\n")
    with pytest.raises(CalibrationError, match="at least two rail marks are needed, found 0"):
        static(bad)


def test_static_calibration_path_is_relative_to_the_pipeline(tmp_path):
    MARKS.save(tmp_path / "marks.yaml")
    params = StaticParams.model_validate({"calibration": "marks.yaml"}, context={BASE_DIR_KEY: tmp_path})
    assert params.calibration == tmp_path / "marks.yaml"
    with pytest.raises(Exception, match="file not found"):
        StaticParams.model_validate({"calibration": "nope.yaml"}, context={BASE_DIR_KEY: tmp_path})


def test_hough_on_straight_track(scene_factory, errors_of):
    finder = get_registry().get("rails", "hough").build(HoughParams(clearance_m=0.6))
    for kw in ({}, {"contrast": -6.0}, {"lateral_m": 1.5}):
        s = scene_factory(**kw)
        rails = finder.find(s.frame())
        assert rails is not None and rails.clearance_m == 0.6
        found = rails.found()
        mean_err, covered, above = errors_of(found, s.truth())
        assert mean_err < 0.2 and covered > 0.75 and above <= 0.5
        slope = np.diff(found.left[:, 0]) / np.diff(found.left[:, 1])
        assert np.ptp(slope) < 1e-9  # a straight line per rail


def test_hough_finds_nothing_on_noise():
    rng = np.random.default_rng(3)
    img = rng.normal(100, 2, (480, 640)).clip(0, 255).astype(np.uint8)
    assert get_registry().get("rails", "hough").build(HoughParams()).find(Frame("r", 0, 0, img)) is None
