"""The `fuzzyh` estimator on an exact flat track: exactness, K, reasons, parameter overrides."""

import numpy as np
import pytest
from calib_flat_track import FlatTrackCamera, build_estimator

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.errors import PipelineError
from fuzzyh_batch.estimators.fuzzyh import PAPER_RULES, default_rules
from fuzzyh_batch.pipeline import load_pipeline
from fuzzyh_batch.types import REASON_ABOVE_HORIZON, REASON_EXTRAPOLATED, Detections, Frame

CAM = FlatTrackCamera(roll_deg=0.5, yaw_deg=0.2)
FRAME = Frame("rec", 0, 0, np.zeros((480, 640), np.uint8))


@pytest.fixture(scope="module")
def cal_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("cal") / "cal.yaml"
    calibrate(CAM.marks(range(400, 951, 50))).save(path)
    return path


@pytest.fixture(scope="module")
def fuzzyh(cal_path):
    return build_estimator("fuzzyh", calibration=cal_path)


def test_exact_on_a_flat_track_with_reasons(fuzzyh):
    d = np.array([100.0, 399.0, 400.0, 455.0, 550.0, 600.0, 777.0, 950.0, 951.0, 2000.0])
    r = fuzzyh.estimate(FRAME, CAM.person_boxes(d, lateral=[0, 1, -1, 2, 0.5, 0, -0.7, 0, 0.3, 0]), None)
    assert r.estimator == "fuzzyh"
    np.testing.assert_allclose(r.metres, d, rtol=1e-6)
    ext = REASON_EXTRAPOLATED
    assert list(r.reasons) == [ext, ext, None, None, None, None, None, None, ext, ext]


def test_above_the_horizon_or_behind_is_nan(fuzzyh):
    u = np.array([100.0, 320.0, 500.0, 320.0])
    hv = CAM.horizon_v(u)
    v = np.array([hv[0] - 10, hv[1], hv[2] - 0.01, 0.0])
    r = fuzzyh.estimate(FRAME, Detections(np.c_[u - 2, v - 10, u + 2, v]), None)
    assert np.isnan(r.metres).all()
    assert list(r.reasons) == [REASON_ABOVE_HORIZON] * 4
    assert len(fuzzyh.estimate(FRAME, Detections.empty(), None)) == 0


def test_never_a_negative_or_infinite_distance(fuzzyh):
    """Foot points anywhere in (and around) the image: a positive finite distance or NaN with
    reason above_horizon."""
    rng = np.random.default_rng(3)
    u, v = rng.uniform(-100, 740, 3000), rng.uniform(-50, 530, 3000)
    r = fuzzyh.estimate(FRAME, Detections(np.c_[u - 1, v - 5, u + 1, v]), None)
    finite = np.isfinite(r.metres)
    assert np.all(r.metres[finite] > 0)
    assert set(r.reasons[~finite]) == {REASON_ABOVE_HORIZON}
    assert set(r.reasons[finite]) <= {None, REASON_EXTRAPOLATED}
    assert finite.sum() > 1000 and (~finite).sum() > 100


def test_k_sums_to_one_covers_the_point_and_is_continuous(fuzzyh):
    """K over H400-600 .. H800-950: sum 1, zero for every range whose span excludes the
    distance, and continuous along the track (no jump between 1 m steps)."""
    d = np.arange(380.0, 970.0, 1.0)
    uv = CAM.ground(np.zeros_like(d), d)
    kd = fuzzyh.distances(uv)[3]
    k = fuzzyh.blend.weights(fuzzyh.project(uv), kd)
    np.testing.assert_allclose(k.sum(axis=1), 1.0, atol=1e-12)
    near, far = fuzzyh.blend.near, fuzzyh.blend.far
    outside = (d[:, None] < near - 1e-6) | (d[:, None] > far + 1e-6)
    inside = (d >= 400) & (d <= 950)
    assert np.all(k[inside][outside[inside]] == 0)
    assert np.abs(np.diff(k, axis=0)).max() < 0.05
    # exactly one range at the outer ends, two in every overlap
    assert np.count_nonzero(k[d == 450.0]) == 1 and np.count_nonzero(k[d == 650.0]) == 2


def test_distance_is_the_k_weighted_blend_of_the_inverse_matrices(fuzzyh):
    """metres == y of (sum_i K_i H_i^-1)(u, v, 1), with each H_i^-1 as the estimator scales it."""
    d = np.array([420.0, 530.0, 650.0, 710.0, 880.0, 930.0])
    uv = CAM.ground(np.array([0.0, 0.7, -0.5, 0.0, 1.0, 0.0]), d)
    metres, ok, _, kd = fuzzyh.distances(uv)
    assert ok.all()
    p = np.c_[uv, np.ones(len(d))]
    k = fuzzyh.blend.weights(fuzzyh.project(uv), kd)
    rows = fuzzyh.blend.rows  # (R, 2, 3): y-row and homogeneous row of each scaled inverse
    blended = np.einsum("nr,rij->nij", k, rows)
    y = np.einsum("nij,nj->ni", blended, p)
    np.testing.assert_allclose(metres, y[:, 0] / y[:, 1], rtol=1e-12)


def test_default_rules_cover_all_pairs_and_hold_the_papers_five():
    rules = default_rules()
    assert len({(dh, v) for dh, v, _ in rules}) == 25
    assert set(PAPER_RULES) <= set(rules)


def test_overrides_change_the_blend_but_not_exactness(cal_path, fuzzyh):
    """Other Kd sets and rules give another Kd (so other K) but, on a flat track, where every
    range matrix is exact, the same exact distance."""
    rules = [{"dh": dh, "v": v, "kd": "far"} for dh, v, _ in default_rules()]
    custom = build_estimator(
        "fuzzyh",
        calibration=cal_path,
        kd={"resolution": 0.05, "sets": {"far": {"shape": "trapmf", "points": [0.6, 0.9, 1.0, 1.0]}}},
        rules=rules,
        dh={"universe_m": [350, 1000], "resolution_m": 2.0, "breakpoints_m": [480, 590, 700, 810, 920]},
        v={"resolution_px": 0.5},
    )
    d = np.array([560.0, 640.0, 870.0])
    uv = CAM.ground(np.zeros(3), d)
    m1, _, _, kd1 = fuzzyh.distances(uv)
    m2, _, _, kd2 = custom.distances(uv)
    assert np.all(kd2 > 0.75) and np.all(np.abs(kd1 - kd2)[:2] > 0.2)
    np.testing.assert_allclose(m2, d, rtol=1e-6)


def test_v_sets_come_from_the_calibration_rows(fuzzyh):
    """The v breakpoints are the image rows of 500..900 m: the peaks of the inner v sets."""
    v_sets = {s.name: s.points for s in fuzzyh.system.inputs[1].sets}
    for name, d in (("mid-high", 600.0), ("mid", 700.0), ("mid-low", 800.0)):
        row = CAM.ground(np.zeros(1), np.array([d]))[0, 1]
        assert v_sets[name][1] == pytest.approx(row, abs=0.05)
    assert v_sets["high"][1] > v_sets["mid-high"][1] > v_sets["mid"][1]  # near = lower in the image


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"rules": [{"dh": "short", "v": "high", "kd": "high"}]}, "no rule fires at dh="),
        ({"rules": [{"dh": "shortish", "v": "high", "kd": "high"}]}, "no set 'shortish'"),
        ({"ranges": ["H400-600", "H700-900"]}, "leave a gap"),
        ({"ranges": ["H400-600", "H500-700", "H400-950"]}, "start and end beyond"),
        ({"ranges": ["H400-600", "H450-650", "H500-700"]}, "no matrix 'H450-650'"),
        ({"full_range": "H1-2"}, "no matrix 'H1-2'"),
        ({"dh": {"breakpoints_m": [500, 600, 600, 800, 900]}}, "strictly increasing"),
        ({"kd": {"sets": {"x": {"shape": "trimf", "points": [0.5, 0.2, 0.9]}}}}, "non-decreasing"),
        ({"v": {"universe_px": [float(CAM.ground([0.0], [700.0])[0, 1]), 480]}}, "inside the v universe"),
    ],
)
def test_bad_parameters_are_refused_when_validated(cal_path, overrides, message):
    """Checked against the calibration while the parameters are validated (before any frame)."""
    with pytest.raises(ValueError, match=message):
        build_estimator("fuzzyh", calibration=cal_path, **overrides)


def test_three_overlapping_ranges_are_refused(tmp_path):
    path = tmp_path / "cal.yaml"
    calibrate(CAM.marks(range(400, 951, 50)), ranges=[(400, 700), (500, 800), (600, 950)]).save(path)
    with pytest.raises(ValueError, match="at most two may"):
        build_estimator("fuzzyh", calibration=path)


def test_a_pipeline_file_overrides_sets_and_rules_and_its_errors_name_the_stage(tmp_path, cal_path, video_factory):
    video_factory("a.mkv", frames=2)
    rules = "".join(f"\n      - {{dh: {dh}, v: {v}, kd: {kd}}}" for dh, v, kd in default_rules())
    text = f"""
name: t
inputs: [a.mkv]
reader: {{use: video}}
detector: {{use: hotspot}}
estimators:
  - use: fuzzyh
    calibration: {cal_path}
    dh: {{breakpoints_m: [480, 590, 700, 810, 920]}}
    kd: {{resolution: 0.02}}
    rules:{rules}
writers: [{{use: csv}}]
output: out/
"""
    (tmp_path / "p.yaml").write_text(text)
    pipeline = load_pipeline(tmp_path / "p.yaml")
    est = pipeline.estimators[0].build()
    assert [s.points[1] for s in est.system.inputs[0].sets[1:4]] == [590.0, 700.0, 810.0]
    np.testing.assert_allclose(est.estimate(FRAME, CAM.person_boxes([640.0]), None).metres, [640.0], rtol=1e-6)
    (tmp_path / "p.yaml").write_text(text.replace("{dh: long, v: low, kd: high}", "{dh: long, v: low, kd: nope}"))
    with pytest.raises(PipelineError, match=r"fuzzyh.*no set 'nope'"):
        load_pipeline(tmp_path / "p.yaml")
