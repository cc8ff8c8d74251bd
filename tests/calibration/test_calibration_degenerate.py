"""Degenerate rail marks and broken calibration files: each is one clear CalibrationError."""

import numpy as np
import pytest
import yaml
from calib_flat_track import FlatTrackCamera

from fuzzyh_batch.calibration import RailMarks, calibrate, load_calibration
from fuzzyh_batch.errors import CalibrationError


def marks(*items, size=(640, 480)):
    return RailMarks(
        image_size=size,
        gauge_m=1.435,
        marks=[{"distance_m": d, "left": left, "right": right} for d, left, right in items],
    )


GOOD_400 = (400, (309.24, 164.99), (330.76, 164.99))
GOOD_950 = (950, (315.47, 138.93), (324.53, 138.93))


def fails(m, match, **kwargs):
    with pytest.raises(CalibrationError, match=match) as info:
        calibrate(m, **kwargs)
    assert "\n" not in str(info.value)
    return str(info.value)


def test_the_good_marks_calibrate():
    assert calibrate(marks(GOOD_400, GOOD_950)).full_range_name == "H400-950"


def test_fewer_than_two_distances():
    fails(marks(GOOD_400), "two or more distances, got 1")


def test_duplicate_distance():
    fails(marks(GOOD_400, GOOD_950, (400, (300.0, 170.0), (340.0, 170.0))), "more than one mark at 400 m")


def test_same_left_and_right_point():
    fails(marks(GOOD_400, (950, (320.0, 139.0), (320.0, 139.0))), "mark at 950 m has the same left and right point")


def test_duplicate_points_across_marks():
    fails(marks(GOOD_400, (950, GOOD_400[1], (324.53, 138.93))), "duplicate points: 400 m left and 950 m left coincide")


def test_collinear_points():
    # The far left point lies on the line through the two near points.
    msg = fails(marks(GOOD_400, (950, (315.0, 164.99), (324.53, 138.93))), "collinear points")
    assert "400 m left, 400 m right and 950 m left" in msg and msg.startswith("H400-950: ")


def test_all_points_on_one_line_least_squares():
    line = [(d, (100.0 + i * 20, 100.0 + i * 20), (110.0 + i * 20, 100.0 + i * 20 + 10)) for i, d in enumerate([400, 500, 600, 700])]
    fails(marks(*line), "collinear points: every image point lies on one line", method="lstsq")


@pytest.mark.parametrize("point", [(-1.0, 150.0), (640.5, 150.0), (320.0, 480.2), (320.0, -0.6)])
def test_points_off_the_image(point):
    fails(marks(GOOD_400, (950, point, (324.53, 138.93)) if point[0] < 320 else (950, (315.47, 138.93), point)),
          r"mark at 950 m: (left|right) point .* is outside the 640x480 image")


def test_swapped_rails():
    fails(marks(GOOD_400, (950, GOOD_950[2], GOOD_950[1])), "left rail point is right of the right rail point")


def test_missing_range_end_names_the_matrix_and_the_marks():
    msg = fails(marks(GOOD_400, GOOD_950), "no rail mark at 600 m", ranges=[(400, 600)])
    assert msg.startswith("H400-600: ") and "marks at: 400, 950" in msg


def test_range_backwards():
    fails(marks(GOOD_400, GOOD_950), "near must be less than far", full_range=(950, 400))


def test_lstsq_needs_two_distances_in_range():
    fails(marks(GOOD_400, GOOD_950, (700, (313.85, 145.70), (326.15, 145.70))), "two or more distances inside 400-600",
          method="lstsq", ranges=[(400, 600)])


def test_source_prefixes_the_message():
    msg = fails(marks(GOOD_400), "two or more", source="site.yaml")
    assert msg.startswith("site.yaml: ")


# ------------------------------------------------------------------ calibration files


@pytest.fixture
def good_file(tmp_path):
    path = tmp_path / "cal.yaml"
    calibrate(FlatTrackCamera().marks([400, 500, 600, 700, 800, 900, 950])).save(path)
    return path


def edit(path, change):
    data = yaml.safe_load(path.read_text())
    change(data)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def load_fails(path, match):
    with pytest.raises(CalibrationError, match=match) as info:
        load_calibration(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: ") and "\n" not in msg
    return msg


def test_singular_matrix_in_file(good_file):
    def singular(d):
        d["matrices"]["H400-600"]["H"] = [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]]

    load_fails(edit(good_file, singular), "matrices.H400-600: singular homography")


def test_matrix_not_3x3(good_file):
    load_fails(edit(good_file, lambda d: d["matrices"]["H500-700"].update(H=[[1, 0], [0, 1]])),
               "matrices.H500-700.H: .*3x3")


def test_missing_key(good_file):
    load_fails(edit(good_file, lambda d: d.pop("matrices")), "matrices: Field required")


def test_unknown_key(good_file):
    load_fails(edit(good_file, lambda d: d.update(matrix={})), "matrix: Extra inputs are not permitted")


def test_unknown_full_range(good_file):
    load_fails(edit(good_file, lambda d: d.update(full_range="H1-2")), "full_range: no matrix named 'H1-2'")


def test_bad_range(good_file):
    load_fails(edit(good_file, lambda d: d["matrices"]["H400-600"].update(range_m=[600, 400])),
               "matrices.H400-600: range_m must be")


def test_degenerate_marks_in_file(good_file):
    load_fails(edit(good_file, lambda d: d["marks"][0].update(left=[900, 100])), "marks: mark at 400 m: left point")


def test_not_yaml_not_mapping_missing(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("image_size: [640, 480\n")
    load_fails(bad, "not valid YAML")
    bad.write_text("- 1\n- 2\n")
    load_fails(bad, "a calibration file is a mapping")
    load_fails(tmp_path / "none.yaml", "cannot read calibration")


def test_full_range_listed_first_whatever_the_file_order(good_file):
    def reorder(d):
        m = d["matrices"]
        d["matrices"] = {k: m[k] for k in reversed(list(m))}

    cal = load_calibration(edit(good_file, reorder))
    assert list(cal.matrices)[0] == "H400-950" and list(cal.matrices)[1] == "H800-950"
    assert [m.name for m in cal.range_matrices()][0] == "H400-600"


def test_unknown_matrix_name(good_file):
    cal = load_calibration(good_file)
    with pytest.raises(CalibrationError, match="no matrix 'H1-2' in the calibration; it has: H400-950, H400-600"):
        cal.matrix("H1-2")
    assert cal.matrix(None) is cal.full_range
    assert np.isfinite(cal.matrix("H400-600").H).all()
