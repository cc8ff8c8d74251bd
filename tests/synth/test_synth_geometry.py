"""Exact geometry: projection, back-projection, rails and marks against closed forms."""

import math

import cv2
import numpy as np
import pytest

from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.synth.track import Track


def level_row(d, fy, cy, h, pitch_deg):
    """Image row of a point on a level track at distance d, straight ahead, centred camera."""
    th = math.radians(pitch_deg)
    return cy + fy * (h * math.cos(th) - d * math.sin(th)) / (d * math.cos(th) + h * math.sin(th))


def level_distance(v, fy, cy, h, pitch_deg):
    th = math.radians(pitch_deg)
    r = (v - cy) / fy
    return h * (math.cos(th) - r * math.sin(th)) / (r * math.cos(th) + math.sin(th))


def test_foot_points_map_back_to_the_true_distance_on_an_ideal_camera(ideal_paper_site):
    r = ideal_paper_site
    cam = r.scenario.camera
    truth = r.truth(0)
    assert len(truth) >= 5
    for obj in truth:
        assert obj.foot[1] == pytest.approx(level_row(obj.distance_m, cam.fx, 239.5, cam.height_m, cam.pitch_deg), abs=1e-6)
        back = level_distance(obj.foot[1], cam.fx, 239.5, cam.height_m, cam.pitch_deg)
        rows_per_metre = abs(level_row(obj.distance_m + 0.5, cam.fx, 239.5, cam.height_m, cam.pitch_deg) - level_row(obj.distance_m - 0.5, cam.fx, 239.5, cam.height_m, cam.pitch_deg))
        assert abs(back - obj.distance_m) * rows_per_metre < 0.05
        lateral, distance = r.backproject([obj.foot])[0]
        assert distance == pytest.approx(obj.distance_m, abs=1e-6)
        assert lateral == pytest.approx(obj.lateral_m, abs=1e-6)


def test_with_distortion_the_foot_point_maps_back_after_undistorting(clean_scenario):
    r = Renderer(clean_scenario("hilly", camera={"vibration": {"amplitude_deg": 0, "random_deg": 0}}))
    cam = r.camera
    assert cam.k1 != 0
    track = r.track
    for obj in r.truth(0):
        ideal = cv2.undistortPoints(np.array([[obj.foot]]), cam.K, cam.dist_coeffs, P=cam.K).reshape(2)
        ray = np.linalg.inv(cam.K) @ np.array([ideal[0], ideal[1], 1.0])
        d = cam.rotation.T @ ray
        # the profile is a level plane to 600 m and a 1.8 % plane after it
        t = -cam.position[2] / d[2]
        y = cam.position[1] + t * d[1]
        if not 0 < y <= 600:
            k = 0.018
            t = (k * (cam.position[1] - 600) - cam.position[2]) / (d[2] - k * d[1])
            y = cam.position[1] + t * d[1]
        distance = track.s_of_h(y)
        rows_per_metre = abs(r.project([[obj.lateral_m, obj.distance_m + 0.5, 0]])[0, 1] - r.project([[obj.lateral_m, obj.distance_m - 0.5, 0]])[0, 1])
        assert abs(distance - obj.distance_m) * rows_per_metre < 0.05, obj


def test_vibration_moves_the_image_and_the_truth_with_it():
    r = Renderer(load_scenario("hilly").with_overrides(duration_s=1.0))
    rows = [r.truth(i)[0].foot[1] for i in range(0, 60, 6)]
    assert np.ptp(rows) > 0.1  # the mount shakes
    for i in (0, 17, 42):
        obj = r.truth(i)[0]
        expected = r.project([[obj.lateral_m, obj.distance_m, 0.0]], index=i)[0]
        assert obj.foot == pytest.approx(tuple(expected), abs=1e-9)
        lateral, distance = r.backproject([obj.foot], index=i)[0]
        assert distance == pytest.approx(obj.distance_m, abs=1e-6)


def test_rails_pass_through_the_marks_and_have_the_gauge_in_pixels(ideal_paper_site):
    r = ideal_paper_site
    rails = r.rails(0)
    marks = r.marks()
    fx = r.scenario.camera.fx
    for m in marks.marks:
        ul, ur = rails.u_at(m.left[1])
        assert float(ul) == pytest.approx(m.left[0], abs=0.01)
        assert float(ur) == pytest.approx(m.right[0], abs=0.01)
        # straight level track, centred camera: gauge in pixels ~ fx * gauge / slant distance
        slant = math.hypot(m.distance_m, r.scenario.camera.height_m)
        assert m.right[0] - m.left[0] == pytest.approx(fx * 1.435 / slant, rel=0.002)
    for obj in r.truth(0):
        assert bool(rails.contains(*obj.foot)) == (abs(obj.lateral_m) <= 0.7175)


def test_default_marks_every_50_m_plus_the_calibration_distances(clean_scenario):
    r = Renderer(clean_scenario("paper-site"))
    d = r.marks().distances
    assert {400, 500, 600, 700, 800, 900, 950} <= set(d)
    assert set(range(50, 1101, 50)) == set(d)  # 41.8 m is the nearest visible distance
    custom = r.marks([420, 950, 5000])
    assert list(custom.distances) == [420, 950]  # 5000 m is beyond the track


def test_marks_of_a_curve_stay_inside_the_image(clean_scenario):
    r = Renderer(clean_scenario("curved"))
    marks = r.marks()
    w, h = r.image_size
    pts = marks.image_points()
    assert (pts[:, 0] >= -0.5).all() and (pts[:, 0] <= w - 0.5).all()
    assert marks.distances.max() < r.scenario.track.visible_length_m
    rails = r.rails(0)
    for obj in r.truth(0):
        assert bool(rails.contains(*obj.foot)) == (abs(obj.lateral_m) <= 0.7175)


def test_points_behind_the_camera_do_not_project(ideal_paper_site):
    uv = ideal_paper_site.project([[0, -10, 0], [0, 500, 0]])
    assert np.isnan(uv[0]).all() and np.isfinite(uv[1]).all()
    assert np.isnan(ideal_paper_site.backproject([[320, 10]])).all()  # the sky


def test_track_coordinates_round_trip_on_a_curved_hilly_track():
    scn = load_scenario("curved").with_overrides(
        track={"profile": [{"from_m": 0, "grade_pct": 0}, {"from_m": 300, "grade_pct": 1.2}, {"from_m": 500, "grade_pct": 2.0}]}
    )
    track = Track(scn.track)
    lateral = np.array([-0.7175, 0.0, 3.0, 0.7175])
    distance = np.array([50.0, 350.0, 480.0, 700.0])
    world = track.to_world(lateral, distance, 1.5)
    back = track.world_to_track(world)
    assert back == pytest.approx(np.stack([lateral, distance, np.full(4, 1.5)], axis=1), abs=1e-9)
    # rays from a camera to surface points hit the surface at those points
    origin = np.array([0.0, 0.0, 3.5])
    surface = track.to_world(lateral, distance)
    t, l, s = track.intersect(origin, surface - origin)
    assert t == pytest.approx(np.ones(4), abs=1e-6)
    assert l == pytest.approx(lateral, abs=1e-5) and s == pytest.approx(distance, abs=1e-5)
    # distances are measured along the slope
    a, b = track.to_world(0, 500.0), track.to_world(0, 510.0)
    assert track.z_of_s(600) - track.z_of_s(500) == pytest.approx(100 * math.sin(math.atan(0.02)))


def test_projection_agrees_with_opencv_for_any_pose_and_distortion(clean_scenario):
    scn = clean_scenario(
        "curved",
        camera={"roll_deg": 2.5, "yaw_deg": -1.0, "pitch_deg": 2.8, "lateral_m": -1.2, "k1": -1.8, "k2": 6.0, "fy": 3600, "cx": 330, "cy": 231},
    )
    r = Renderer(scn)
    cam = r.camera
    lateral = np.array([-0.7175, 0.7175, 0.0, 2.0, -3.0])
    distance = np.array([60.0, 120.0, 250.0, 400.0, 30.0])
    world = r.track.to_world(lateral, distance, np.array([0.0, 0.0, 1.7, 0.0, 0.5]))
    rvec, _ = cv2.Rodrigues(cam.rotation)
    tvec = -cam.rotation @ cam.position
    expected = cv2.projectPoints(world, rvec, tvec, cam.K, cam.dist_coeffs)[0].reshape(-1, 2)
    assert r.project(np.stack([lateral, distance, [0.0, 0.0, 1.7, 0.0, 0.5]], axis=1)) == pytest.approx(expected, abs=1e-6)
    # and back: image points of surface points meet the surface where they came from
    surface = np.stack([lateral, distance, np.zeros(5)], axis=1)
    back = r.backproject(r.project(surface))
    assert back == pytest.approx(surface[:, :2], abs=1e-4)


def test_undistortion_inverts_strong_wide_angle_distortion():
    from fuzzyh_batch.synth.camera import Camera, rotation_world_to_camera

    cam = Camera(500.0, 500.0, 319.5, 239.5, -0.3, 0.05, np.zeros(3), rotation_world_to_camera(0, 0, 0))
    u, v = np.meshgrid(np.linspace(0, 639, 9), np.linspace(0, 479, 7))
    x, y = cam.undistort_normalized((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy)
    xd, yd = cam.distort(x, y)
    assert xd * cam.fx + cam.cx == pytest.approx(u, abs=1e-9)
    assert yd * cam.fy + cam.cy == pytest.approx(v, abs=1e-9)
    # (cv2.undistortPoints with its default 5 iterations is 12 px off in these corners)
