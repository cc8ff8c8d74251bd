"""Estimators on a calibration made from a camera model with lens distortion: foot points are
undistorted before they meet a matrix, so a flat track is exact through a distorting lens;
pinhole-height takes the model's fy."""

from __future__ import annotations

import numpy as np
import pytest

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.calibration.camera import CameraModel
from fuzzyh_batch.calibration.from_camera import calibrate_camera
from fuzzyh_batch.estimators.fuzzyh import FuzzyhEstimator, FuzzyhParams
from fuzzyh_batch.estimators.homography import HomographyEstimator, HomographyParams
from fuzzyh_batch.estimators.multi_homography import MultiHomographyEstimator, MultiHomographyParams
from fuzzyh_batch.estimators.pinhole_height import PinholeHeightEstimator, PinholeHeightParams
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.types import Detections, Frame


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lens")
    # hilly's lens (k1 -2.5, k2 8), turned and rolled a little, over a straight level track
    scenario = load_scenario("hilly").with_overrides(
        camera={"yaw_deg": 1.2, "roll_deg": 0.5},
        track={"profile": [{"from_m": 0, "grade_pct": 0}], "visible_length_m": 1100},
    )
    cam = scenario.camera
    camera = CameraModel(image_size=cam.image_size, fx=cam.fx, height_m=cam.height_m, pitch_deg=cam.pitch_deg,
                         yaw_deg=cam.yaw_deg, roll_deg=cam.roll_deg, k1=cam.k1, k2=cam.k2)  # fmt: skip
    calibrate_camera(camera, source="camera.yaml").save(folder / "camera-cal.yaml")
    renderer = Renderer(scenario)
    calibrate(renderer.marks()).save(folder / "marks-cal.yaml")
    return folder, renderer


def boxes_at(renderer, d: np.ndarray, x: np.ndarray) -> Detections:
    feet = renderer.project(np.c_[x, d, np.zeros_like(d)])
    tops = renderer.project(np.c_[x, d, np.full_like(d, 1.75)])
    return Detections(np.c_[feet[:, 0] - 2, tops[:, 1], feet[:, 0] + 2, feet[:, 1]], label=["person"] * len(d))


def test_plane_estimators_undistort_the_foot_points(site):
    folder, renderer = site
    d = np.linspace(400.0, 950.0, 45)
    x = np.resize([0.0, -1.5, 1.5], len(d))
    dets = boxes_at(renderer, d, x)
    frame = Frame("t", 0, 0, np.zeros((480, 640), np.uint8))
    makers = [
        lambda cal: HomographyEstimator(HomographyParams(calibration=cal)),
        lambda cal: MultiHomographyEstimator(MultiHomographyParams(calibration=cal)),
        lambda cal: MultiHomographyEstimator(MultiHomographyParams(calibration=cal, ranges="consecutive")),
        lambda cal: FuzzyhEstimator(FuzzyhParams(calibration=cal)),
    ]
    for make in makers:
        corrected = make(folder / "camera-cal.yaml").estimate(frame, dets, None).metres
        plain = make(folder / "marks-cal.yaml").estimate(frame, dets, None).metres
        np.testing.assert_allclose(corrected, d, rtol=1e-8)
        # the marks' homographies bend with the lens: a few centimetres at 400-950 m for this long lens
        assert 2e-5 < np.max(np.abs(plain - d) / d) < 1e-3


def test_pinhole_height_takes_the_camera_models_fy(site):
    folder, renderer = site
    d = np.array([420.0, 700.0, 940.0])
    dets = boxes_at(renderer, d, np.zeros(3))
    frame = Frame("t", 0, 0, np.zeros((480, 640), np.uint8))
    est = PinholeHeightEstimator(PinholeHeightParams(calibration=folder / "camera-cal.yaml"))
    assert est.focal_px == renderer.scenario.camera.fx
    # depth along the optical axis, not the track: within the 1.6 degree pitch's cosine
    np.testing.assert_allclose(est.estimate(frame, dets, None).metres, d, rtol=2e-3)
