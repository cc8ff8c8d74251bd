"""The `homography` and `multi-homography` estimators, built through the registry."""

import numpy as np
import pytest
from pydantic import ValidationError
from calib_flat_track import FlatTrackCamera, build_estimator as build

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.errors import CalibrationError
from fuzzyh_batch.types import REASON_ABOVE_HORIZON, REASON_EXTRAPOLATED, Detections, Frame

CAM = FlatTrackCamera(roll_deg=0.5, yaw_deg=0.2)
FRAME = Frame("rec", 0, 0, np.zeros((480, 640), np.uint8))


@pytest.fixture
def cal_path(tmp_path):
    path = tmp_path / "cal.yaml"
    calibrate(CAM.marks(range(400, 951, 50))).save(path)
    return path


def people(distances, lateral=0.0, cam=CAM):
    return cam.person_boxes(distances, lateral)


def test_homography_is_exact_with_reasons(cal_path):
    est = build("homography", calibration=cal_path)
    d = np.array([100.0, 399.0, 400.0, 650.0, 950.0, 951.0, 2000.0])
    r = est.estimate(FRAME, people(d, lateral=[0, 1, -1, 3, 0, 0.5, 0]), None)
    np.testing.assert_allclose(r.metres, d, rtol=1e-6)
    assert list(r.reasons) == [REASON_EXTRAPOLATED, REASON_EXTRAPOLATED, None, None, None, REASON_EXTRAPOLATED, REASON_EXTRAPOLATED]


def test_homography_named_matrix_and_its_range(cal_path):
    est = build("homography", calibration=cal_path, matrix="H500-700")
    r = est.estimate(FRAME, people([450, 600, 800]), None)
    np.testing.assert_allclose(r.metres, [450, 600, 800], rtol=1e-6)
    assert list(r.reasons) == [REASON_EXTRAPOLATED, None, REASON_EXTRAPOLATED]
    with pytest.raises(ValidationError, match="no matrix 'H1-2' in .*cal.yaml; it has: H400-950, H400-600"):
        build("homography", calibration=cal_path, matrix="H1-2")
    with pytest.raises(ValidationError, match="no matrix 'H1-2'"):
        build("multi-homography", calibration=cal_path, matrices=["H400-600", "H1-2"])


@pytest.mark.parametrize("name", ["homography", "multi-homography", "pinhole-height", "rail-gauge"])
def test_a_broken_calibration_is_a_parameter_error(tmp_path, name):
    bad = tmp_path / "bad.yaml"
    bad.write_text("image_size: [640, 480]\nmarks: []\nmatrices: {}\n")
    with pytest.raises(ValidationError, match="bad.yaml: matrices: the calibration has no matrix"):
        build(name, calibration=bad)


def test_the_pipeline_loader_reports_a_broken_calibration(tmp_path):
    from fuzzyh_batch.errors import PipelineError
    from fuzzyh_batch.pipeline import load_pipeline

    (tmp_path / "cal.yaml").write_text("image_size: [640, 480]\nmarks: []\nmatrices: {}\n")
    (tmp_path / "p.yaml").write_text(
        "reader: {use: synthetic}\ndetector: {use: hotspot}\nestimators: [{use: homography, calibration: cal.yaml}]\n"
    )
    with pytest.raises(PipelineError, match="calibration.*the calibration has no matrix"):
        load_pipeline(tmp_path / "p.yaml")
    # Not checking files (as calibrate-footage does): the file is not read.
    assert load_pipeline(tmp_path / "p.yaml", check_files=False).estimators[0].use == "homography"


def test_an_edited_calibration_is_read_again(tmp_path):
    path = tmp_path / "cal.yaml"
    calibrate(CAM.marks([400, 950])).save(path)
    first = build("homography", calibration=path).matrix
    assert build("homography", calibration=path).matrix is first  # cached
    calibrate(CAM.marks([400, 950]), full_range=(400, 950), ranges=[(400, 950)]).save(path)
    path.write_text(path.read_text().replace("H400-950", "H400-950x"))
    assert build("homography", calibration=path).matrix.name == "H400-950x"


@pytest.mark.parametrize("name", ["homography", "multi-homography"])
def test_above_the_horizon_is_nan_never_negative_or_infinite(cal_path, name):
    est = build(name, calibration=cal_path)
    u = np.array([100.0, 320.0, 500.0, 320.0])
    hv = CAM.horizon_v(u)
    v = np.array([hv[0] - 10, hv[1], hv[2] - 0.01, 0.0])
    boxes = np.c_[u - 2, v - 10, u + 2, v]
    r = est.estimate(FRAME, Detections(boxes), None)
    assert np.isnan(r.metres).all()
    assert list(r.reasons) == [REASON_ABOVE_HORIZON] * 4


def test_empty_frame(cal_path):
    for name in ("homography", "multi-homography"):
        r = build(name, calibration=cal_path).estimate(FRAME, Detections.empty(), None)
        assert len(r) == 0


def test_multi_homography_picks_the_range_by_foot_row(cal_path):
    est = build("multi-homography", calibration=cal_path)
    assert [m.name for m in est.matrices] == ["H400-600", "H500-700", "H600-800", "H700-900", "H800-950"]
    rows = {m.name: m.rows for m in est.matrices}
    v = lambda d: float(CAM.ground(0, d)[0, 1])  # noqa: E731
    # 450 m: only H400-600's rows hold it. Where ranges overlap (e.g. 560 m: H400-600 and
    # H500-700), the one whose centre row is nearest the foot row.
    choose = lambda d: est.matrices[int(est.choose(np.array([v(d)]))[0])].name  # noqa: E731
    assert choose(450) == "H400-600"
    for d in (520, 560, 590, 640, 720, 870, 930):
        candidates = [n for n, (near, far) in rows.items() if min(near, far) <= v(d) <= max(near, far)]
        best = min(candidates, key=lambda n: abs(v(d) - 0.5 * sum(rows[n])))
        assert choose(d) == best
    # Nearer than every range: the nearest range; farther: the farthest.
    assert choose(200) == "H400-600" and choose(1500) == "H800-950"
    d = np.array([200.0, 450.0, 560.0, 875.0, 950.0, 1500.0])
    r = est.estimate(FRAME, people(d, lateral=2.0), None)
    np.testing.assert_allclose(r.metres, d, rtol=1e-6)
    assert list(r.reasons) == [REASON_EXTRAPOLATED, None, None, None, None, REASON_EXTRAPOLATED]


def test_multi_homography_consecutive_and_named(cal_path):
    est = build("multi-homography", calibration=cal_path, ranges="consecutive")
    assert len(est.matrices) == 11 and est.matrices[0].name == "H400-450"
    d = np.array([410.0, 615.0, 949.0])
    np.testing.assert_allclose(est.estimate(FRAME, people(d), None).metres, d, rtol=1e-6)
    est = build("multi-homography", calibration=cal_path, matrices=["H800-950", "H400-600"])
    assert [m.name for m in est.matrices] == ["H400-600", "H800-950"]


def test_multi_homography_needs_range_matrices(tmp_path):
    path = tmp_path / "only-full.yaml"
    calibrate(CAM.marks([400, 950])).save(path)
    with pytest.raises(CalibrationError, match="no range matrices; calibrate with --range, or set ranges: consecutive"):
        build("multi-homography", calibration=path)
    assert len(build("multi-homography", calibration=path, ranges="consecutive").matrices) == 1


def test_multi_homography_is_better_than_one_matrix_on_a_bent_track(tmp_path):
    """A track whose slope changes (two planes): range matrices follow it, one matrix cannot."""
    near_cam = FlatTrackCamera()
    far_cam = FlatTrackCamera(pitch_deg=1.3)  # the far part looks as if seen more steeply
    marks = near_cam.marks([400, 500, 600])
    far = far_cam.marks([700, 800, 900, 950])
    joined = marks.model_copy(update={"marks": list(marks.marks) + list(far.marks)})
    path = tmp_path / "bent.yaml"
    calibrate(joined, ranges=[(400, 600), (700, 950)]).save(path)
    d_near, d_far = np.array([450.0, 550.0]), np.array([750.0, 850.0, 930.0])
    dets = Detections.concatenate([people(d_near, cam=near_cam), people(d_far, cam=far_cam)])
    truth = np.r_[d_near, d_far]
    single = build("homography", calibration=path).estimate(FRAME, dets, None).metres
    multi = build("multi-homography", calibration=path).estimate(FRAME, dets, None).metres
    assert np.max(np.abs(multi - truth)) < 1e-3 < np.max(np.abs(single - truth))


def test_a_calibration_of_matrices_only(tmp_path):
    """A hand-made calibration with matrices and no marks: the plane estimators work, the ones
    that need marks say so."""
    import yaml

    path = tmp_path / "cal.yaml"
    calibrate(CAM.marks([400, 950])).save(path)
    data = yaml.safe_load(path.read_text())
    data["marks"] = []
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    d = np.array([500.0, 900.0])
    np.testing.assert_allclose(build("homography", calibration=path).estimate(FRAME, people(d), None).metres, d, rtol=1e-6)
    with pytest.raises(CalibrationError, match="cal.yaml: no rail marks to derive the focal length from"):
        build("pinhole-height", calibration=path)
    with pytest.raises(CalibrationError, match="rail-gauge needs rail marks at two or more distances"):
        build("rail-gauge", calibration=path)
    assert build("pinhole-height", calibration=path, focal_px=5000).focal_px == 5000
    gauge = build("rail-gauge", calibration=path, focal_px=5000).estimate(FRAME, people(d), None)
    assert list(gauge.reasons) == ["no_rails", "no_rails"]  # no frame rails, no marks to fall back on
