"""`fuzzyh-batch calibrate`: marks file in, calibration file out, a table of errors printed."""

import numpy as np
from calib_flat_track import FlatTrackCamera
from click.testing import CliRunner

from fuzzyh_batch.calibration import load_calibration
from fuzzyh_batch.cli.main import cli


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def write_marks(tmp_path, distances=range(400, 951, 50)):
    path = tmp_path / "marks.yaml"
    FlatTrackCamera().marks(distances).save(path)
    return path


def test_calibrate_writes_the_paper_matrices_and_prints_every_mark(tmp_path):
    marks, out = write_marks(tmp_path), tmp_path / "cal.yaml"
    result = run("calibrate", marks, "-o", out)
    assert result.exit_code == 0, result.output
    cal = load_calibration(out)
    assert list(cal.matrices) == ["H400-950", "H400-600", "H500-700", "H600-800", "H700-900", "H800-950"]
    lines = result.output.splitlines()
    # One line per matrix and mark: 6 matrices x 12 marks.
    table = [line for line in lines if line.startswith("H") and " m, rows " not in line]
    assert len(table) == 6 * 12
    row = next(line.split() for line in table if line.split()[:2] == ["H400-600", "500"])
    estimate, error_m, error_pct = float(row[2]), float(row[3]), float(row[4])
    assert abs(estimate - 500) < 0.01 and abs(error_m) < 0.01 and abs(error_pct) < 0.01
    assert any(line.startswith("H400-600") and "950" in line and "(outside its range)" in line for line in table)
    assert any(line.startswith("H800-950: ends, marks 800, 950 m") for line in lines)
    assert result.output.strip().endswith("H700-900, H800-950)")


def test_calibrate_options(tmp_path):
    marks, out = write_marks(tmp_path), tmp_path / "cal.yaml"
    result = run("calibrate", marks, "-o", out, "--full-range", 450, 900, "--range", 450, 650, "--range", 650, 900,
                 "--method", "lstsq")
    assert result.exit_code == 0, result.output
    cal = load_calibration(out)
    assert list(cal.matrices) == ["H450-900", "H450-650", "H650-900"]
    assert cal.matrices["H450-650"].marks_m == (450, 500, 550, 600, 650)
    assert {m.method for m in cal.matrices.values()} == {"lstsq"}
    result = run("calibrate", marks, "-o", out, "--consecutive")
    assert len(load_calibration(out).range_matrices()) == 5 + 11


def test_calibrate_errors_are_one_line(tmp_path):
    marks, out = write_marks(tmp_path, [400, 950]), tmp_path / "cal.yaml"
    result = run("calibrate", marks, "-o", out, "--range", 400, 600)
    assert result.exit_code == 2
    assert result.output.strip().splitlines() == [f"error: {marks}: H400-600: no rail mark at 600 m; marks at: 400, 950"]
    assert not out.exists()
    marks.write_text("image_size: [640, 480]\nmarks: [{distance_m: 400, left: [1, 2], right: [3, 2]}]\n")
    result = run("calibrate", marks, "-o", out)
    assert result.exit_code == 2 and "need rail marks at two or more distances" in result.output
    result = run("calibrate", tmp_path / "missing.yaml", "-o", out)
    assert result.exit_code == 2 and "cannot read rail marks" in result.output


def test_a_written_calibration_reproduces_the_marks(tmp_path):
    marks, out = write_marks(tmp_path), tmp_path / "cal.yaml"
    run("calibrate", marks, "-o", out)
    cal = load_calibration(out)
    cam = FlatTrackCamera()
    d = np.array([420.0, 777.0, 940.0])
    # The marks file keeps 4 decimals of a pixel: ~1 cm at 950 m.
    np.testing.assert_allclose(cal.full_range.distance(cam.ground([0.2, -0.5, 1.0], d)), d, atol=0.05)


def test_calibrate_tells_a_curve_and_can_be_told_the_track_s_shape(tmp_path):
    from calib_flat_track import CurvedTrackCamera

    marks, out = tmp_path / "marks.yaml", tmp_path / "cal.yaml"
    CurvedTrackCamera().marks(range(50, 601, 50)).save(marks)
    result = run("calibrate", marks, "-o", out)
    assert result.exit_code == 0, result.output
    assert result.output.startswith("curved track: straight to 100.0 m, then radius 2000.0 m (right-hand); marks fitted to 0.000 px RMS")
    # every matrix reproduces every mark, distances along the curve (the file's marks are
    # rounded to 1e-4 px: a few centimetres at 600 m)
    table = [line.split() for line in result.output.splitlines() if line.startswith("H") and " m, rows " not in line]
    assert max(abs(float(row[3])) for row in table) < 0.05
    assert load_calibration(out).centreline.radius_m > 0
    result = run("calibrate", marks, "-o", out, "--track", "straight")
    assert result.exit_code == 0 and "curved track" not in result.output and load_calibration(out).centreline is None
    result = run("calibrate", marks, "-o", out, "--track", "bent")
    assert result.exit_code == 2 and "'bent' is not one of 'auto', 'straight', 'curved'" in result.output
