"""The camera's pitch against its calibration, measured on the rails near it."""

from dataclasses import replace

import cv2
import numpy as np
import pytest
from calib_flat_track import FlatTrackCamera

from fuzzyh_batch.motion import (
    PITCH_FEW_ROWS,
    PITCH_FROM_MARKS,
    PITCH_HELD,
    PITCH_NO_RAILS,
    PITCH_POOR_FIT,
    GaugeLaw,
    MotionParams,
    RailPitch,
)
from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.types import Frame, Rails

CAL = FlatTrackCamera(focal_px=4200.0, camera_height_m=2.4, pitch_deg=1.5)
MARKS = CAL.marks(range(50, 1001, 50))


def true_offset(cam: FlatTrackCamera) -> float:
    """How far the rails' vanishing point moved against the calibrated camera, pixels."""
    return float(cam.vanishing_point([0, 1, 0])[1] - CAL.vanishing_point([0, 1, 0])[1])


def meter(**params) -> RailPitch:
    p = MotionParams(**params)
    return RailPitch(GaugeLaw.from_marks(MARKS, p.min_gauge_px), p)


def test_the_calibration_s_gauge_law_is_the_plane_s():
    law = GaugeLaw.from_marks(MARKS, 15.0)
    # on a level track the gauge in pixels grows by gauge / height per row, from the horizon
    assert law.slope == pytest.approx(1.435 / 2.4 * np.cos(np.radians(1.5)) ** 2, rel=1e-3)
    assert law.vanishing_row == pytest.approx(CAL.vanishing_point([0, 1, 0])[1], abs=1e-6)


@pytest.mark.parametrize("pitch_deg, height_change_m", [(0.04, 0.0), (-0.05, 0.0), (0.0, 0.0), (0.03, 0.02), (-0.02, -0.015)])
def test_exact_rails_give_the_vanishing_row_s_shift(pitch_deg, height_change_m):
    """A pitch moves the rails' vanishing row by about f x angle; a bounce (another height)
    changes the gauge law's slope but not the row: the offset stays a pure pitch measure."""
    cam = replace(CAL, pitch_deg=CAL.pitch_deg - pitch_deg, camera_height_m=CAL.camera_height_m + height_change_m)
    rails = cam.rails()
    estimate = meter().measure(rails)
    assert estimate.reason is None and rails.pitch_reason is None
    assert estimate.offset_px == rails.pitch_offset_px == pytest.approx(true_offset(cam), abs=0.01)
    assert true_offset(cam) == pytest.approx(4200 * np.radians(pitch_deg), rel=0.01, abs=1e-9)


def test_a_short_vibrating_clip_is_measured_to_a_fraction_of_a_pixel():
    """Rendered footage of the approach (0.04 deg jitter, 0.03 deg sway: a few pixels), the
    region-growing finder's rails and the frames' images: RMS error against the truth's pitch
    offset a few hundredths of a pixel (the finder's polylines alone give about 0.1 px)."""
    r = Renderer(load_scenario("approach").with_overrides(duration_s=0.5))
    marks = r.marks()
    spec = get_registry().get("rails", "region-growing")
    finder = spec.build(spec.params.model_validate({}))
    p = MotionParams()
    pitch = RailPitch(GaugeLaw.from_marks(marks, p.min_gauge_px), p, marks.image_size)
    errors, truth = [], []
    for i in range(r.frame_count):
        frame = r.frame(i)
        estimate = pitch.frame(frame, finder.find(frame))
        truth.append(r.pitch_offset_px(i))
        if estimate.offset_px is not None:
            errors.append(estimate.offset_px - truth[-1])
    assert np.std(truth) > 1.0  # the picture did shake
    assert pitch.counts["measured"] >= r.frame_count - 2
    assert np.sqrt(np.mean(np.square(errors))) < 0.05


def short(rails: Rails, rows: float) -> Rails:
    """The same rails, known only on their farthest ``rows`` rows."""
    top = rails.top_row
    keep = lambda p: p[p[:, 1] <= top + rows]  # noqa: E731
    return Rails(keep(rails.left), keep(rails.right), gauge_m=rails.gauge_m)


def test_without_near_rails_the_last_value_is_held_then_none():
    cam = replace(CAL, pitch_deg=CAL.pitch_deg - 0.04)
    pitch = meter(hold_frames=2)
    outcomes = []
    for kind in ("good", "far", None, "far", "far", "good"):  # each frame its own rails
        rails = None if kind is None else cam.rails() if kind == "good" else short(cam.rails(), 20)
        estimate = pitch.measure(rails)  # on the (exact) polylines
        outcomes.append((estimate.reason, None if estimate.offset_px is None else round(estimate.offset_px, 6)))
        if kind == "far" and estimate.reason == PITCH_HELD:
            assert rails.pitch_offset_px == estimate.offset_px and rails.pitch_reason == PITCH_HELD
    measured = round(true_offset(cam), 6)
    assert [o[0] for o in outcomes] == [None, PITCH_HELD, PITCH_NO_RAILS, PITCH_FEW_ROWS, PITCH_FEW_ROWS, None]
    # held: the last measurement, on the frame's rails too; a frame without rails has nothing to carry it
    assert outcomes[1][1] == pytest.approx(measured, abs=0.01) and outcomes[2][1] is None and outcomes[3][1] is None
    assert dict(pitch.counts) == {"measured": 2, PITCH_HELD: 1, PITCH_NO_RAILS: 1, PITCH_FEW_ROWS: 2}


def test_a_fresh_meter_holds_nothing():
    pitch = meter()
    assert pitch.measure(short(CAL.rails(), 20)).offset_px is None


def test_rails_that_do_not_follow_a_plane_are_a_poor_fit():
    rails = CAL.rails()
    bent = rails.left.copy()
    near = bent[:, 1] > 300
    bent[near, 0] -= 0.05 * (bent[near, 1] - 300)  # the left rail kinks outwards below row 300
    estimate = meter().measure(Rails(bent, rails.right, gauge_m=rails.gauge_m))
    assert estimate.offset_px is None and estimate.reason == PITCH_POOR_FIT


def test_rails_of_another_camera_are_a_poor_fit():
    """A gauge law whose slope is far from the calibration's: other rails, or the wrong file."""
    other = replace(CAL, camera_height_m=3.5)
    assert meter().measure(other.rails()).reason == PITCH_POOR_FIT


def test_static_rails_and_a_finder_s_own_measurement_are_kept():
    spec = get_registry().get("rails", "static")
    import tempfile, pathlib  # noqa: E401

    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / "marks.yaml"
        MARKS.save(path)
        static = spec.build(spec.params.model_validate({"calibration": path})).find(Frame("r", 0, 0, np.zeros((480, 640), np.uint8)))
    pitch = meter()
    assert static.pitch_reason == PITCH_FROM_MARKS
    assert pitch.measure(static).offset_px is None and static.pitch_reason == PITCH_FROM_MARKS
    own = CAL.rails()
    own.pitch_offset_px = 1.25  # a third-party finder that measures the pitch its own way
    assert pitch.measure(own).offset_px == 1.25 and own.pitch_reason is None
    # and it counts as a measurement for the hold
    assert pitch.measure(short(CAL.rails(), 20)) .offset_px == 1.25


def test_a_calibration_needs_marks_at_two_distances():
    with pytest.raises(ValueError, match="two or more distances"):
        GaugeLaw.from_marks(CAL.marks([400]), 15.0)


@pytest.mark.parametrize("contrast", [-40.0, 25.0])  # rails darker or brighter than the ballast
def test_a_rail_s_centre_is_measured_on_the_image_whatever_its_sub_pixel_position(contrast):
    """Rails of known centres, 0.6 to 6 px wide, seen through a lens (blurred, sigma 0.5 px,
    then sampled by the pixels) on a sloping background with sleepers across, polylines
    0.4 px off: the centroids find the centres to a few hundredths of a pixel on each row
    (the errors depend on the sub-pixel position: a fit over hundreds of rows averages them)."""
    from fuzzyh_batch.motion import rail_centres

    rng = np.random.default_rng(3)
    v = np.arange(200.0, 480.0, 7.0)
    width = 0.6 + (v - 200) / 280 * 5.4
    left, right = 300.0 - 0.3 * (v - 200) + rng.uniform(0, 1, len(v)), 340.0 + 0.3 * (v - 200) + rng.uniform(0, 1, len(v))
    fine = np.arange(0, 640, 0.01) - 0.495  # 100 samples a pixel
    image = np.zeros((480, 640))
    image += 100.0 + 0.02 * np.arange(640.0)[None, :] + 8.0 * ((np.arange(480) // 6) % 2)[:, None]  # ramp and sleepers
    blur = np.exp(-0.5 * (np.arange(-300, 301) * 0.01 / 0.5) ** 2).astype(np.float32)
    for centre in (left, right):
        box = (np.abs(fine[None, :] - centre[:, None]) <= width[:, None] / 2).astype(np.float32)
        seen = cv2.filter2D(box, -1, (blur / blur.sum())[None, :], borderType=cv2.BORDER_CONSTANT)
        image[v.astype(int)] += contrast * seen.reshape(len(v), 640, 100).mean(axis=2)
    rails = Rails(np.c_[left + 0.4, v], np.c_[right - 0.4, v], gauge_m=1.435)
    got = rail_centres(image, rails, v, rail_width_m=1.435 * width.mean() / (right - left).mean())
    np.testing.assert_allclose(got[:, 0], left, atol=0.03)
    np.testing.assert_allclose(got[:, 1], right, atol=0.03)
    assert np.sqrt(np.mean((got - np.c_[left, right]) ** 2)) < 0.012


@pytest.mark.parametrize("pitch_deg", [0.0, 0.03, -0.04])
def test_on_a_curve_the_calibrated_rails_are_compared_on_the_frame_s_own_rows(tmp_path, pitch_deg):
    """Along an image row the gauge of a curve is not the straight law's: the marks' line and
    the frame's near rows' line differ by 0.08 px on a camera that did not move (the ``curved``
    scenario's rails gave -0.09 px). The calibrated rails fitted over the frame's rows do not."""
    from calib_flat_track import CurvedTrackCamera

    from fuzzyh_batch.calibration import calibrate

    curve = CurvedTrackCamera()
    path = tmp_path / "cal.yaml"
    calibrate(curve.marks(range(50, 601, 50))).save(path)
    tilted = replace(curve, pitch_deg=curve.pitch_deg - pitch_deg)
    expected = float(tilted.vanishing_point([0, 1, 0])[1] - curve.vanishing_point([0, 1, 0])[1])
    params = MotionParams(calibration=path)
    estimate = RailPitch.from_params(params).measure(tilted.rails(near_m=20.0, far_m=600.0))
    assert estimate.reason is None and estimate.offset_px == pytest.approx(expected, abs=0.005)
    straight_law = RailPitch(GaugeLaw.from_marks(curve.marks(range(50, 601, 50)), params.min_gauge_px), params)
    assert abs(straight_law.measure(tilted.rails(near_m=20.0, far_m=600.0)).offset_px - expected) > 0.05
