"""A camera on a moving train: it runs along the track, pitches and turns with it, shakes on its
mount, and the truth says where it is and how far its picture has moved."""

import math

import numpy as np
import pytest
from click.testing import CliRunner

from fuzzyh_batch.cli.main import cli
from fuzzyh_batch.synth import Renderer, ScenarioError, load_scenario
from fuzzyh_batch.synth.scenario import Scenario

STILL = {"vibration": {"random_deg": 0.0, "sway_deg": 0.0, "amplitude_deg": 0.0}}


def level_row(d, fy, cy, h, pitch_deg):
    """Image row of a point on a level track at distance d straight ahead of a centred camera."""
    th = math.radians(pitch_deg)
    return cy + fy * (h * math.cos(th) - d * math.sin(th)) / (d * math.cos(th) + h * math.sin(th))


def test_people_come_nearer_at_the_train_s_speed(clean_scenario):
    r = Renderer(clean_scenario("approach", duration_s=2.0, camera=STILL))
    speed = 80 / 3.6
    cam = r.scenario.camera
    first, later = ({o.object_id: o for o in r.truth(i)} for i in (0, 40))  # 40 frames = 1.6 s at 25 fps
    assert r.chainage(40) == pytest.approx(1.6 * speed)
    for pid, obj in later.items():
        assert first[pid].distance_m - obj.distance_m == pytest.approx(1.6 * speed)
        if abs(obj.lateral_m) < 1:  # straight ahead: the closed-form row of a level track
            assert obj.foot[1] == pytest.approx(level_row(obj.distance_m, cam.fx, 239.5, cam.height_m, cam.pitch_deg), abs=1e-6)
    # on a level straight track the rails right in front of the camera look the same in every frame
    assert r.rails(40).u_at(400.0)[0] == pytest.approx(r.rails(0).u_at(400.0)[0], abs=1e-9)
    assert r.pitch_offset_px(0) == r.pitch_offset_px(40) == pytest.approx(0.0, abs=1e-9)


def test_on_a_climb_the_camera_pitches_with_the_track(clean_scenario):
    """Once the train is on the climb, the track ahead looks as a level one does: the camera
    is mounted on the body, which lies along the track."""
    scn = clean_scenario("approach-hilly", camera=STILL, train={"start_m": 300}, track={"curve": None})
    r = Renderer(scn)
    cam = scn.camera
    ahead = [o for o in r.truth(0) if abs(o.lateral_m) < 1]
    assert ahead
    for obj in ahead:
        assert obj.foot[1] == pytest.approx(level_row(obj.distance_m, cam.fx, 239.5, cam.height_m, cam.pitch_deg), abs=1e-6)
    assert r.pitch_offset_px(0) == pytest.approx(0.0, abs=1e-6)
    # before the climb, the track ahead rises out of the plane under the train: it looks higher
    before = Renderer(scn.with_overrides(train={"start_m": 0}))
    obj = next(o for o in before.truth(0) if o.object_id == ahead[0].object_id)
    assert obj.foot[1] < level_row(obj.distance_m, cam.fx, 239.5, cam.height_m, cam.pitch_deg) - 20
    # over the gradient change, the body (between bogies 15 m apart) pitches up gradually
    crossing = Renderer(scn.with_overrides(train={"start_m": 127.5}))
    assert 0.3 < -crossing.pitch_offset_px(0) / (cam.fx * math.atan(0.01)) < 0.7


def test_the_marks_are_those_of_the_camera_as_mounted_over_a_level_straight_track(clean_scenario):
    hilly = Renderer(clean_scenario("approach-hilly", camera=STILL))
    level = Renderer(clean_scenario("approach", camera=STILL))
    assert hilly.scenario.camera == level.scenario.camera
    a, b = hilly.marks(), level.marks()
    common = sorted(set(a.distances) & set(b.distances))
    assert len(common) >= 20  # every 50 m to the end of the shorter track
    pairs = [(a.at(d), b.at(d)) for d in common]
    assert max(abs(p - q) for m, n in pairs for p, q in zip(m.left + m.right, n.left + n.right)) < 1e-9
    cam = level.scenario.camera
    assert a.at(900).left[1] == pytest.approx(level_row(900, cam.fx, 239.5, cam.height_m, cam.pitch_deg), abs=1e-6)


def test_the_truth_pitch_offset_is_how_far_the_picture_moved(clean_scenario):
    shaken = Renderer(clean_scenario("approach", duration_s=1.0))
    still = Renderer(clean_scenario("approach", duration_s=1.0, camera=STILL))
    offsets = np.array([shaken.pitch_offset_px(i) for i in range(shaken.frame_count)])
    # 0.04 deg jitter and 0.03 deg sway at fx 4200: a few pixels
    assert 1.5 < offsets.std() < 6
    for i in (3, 17):
        for a, b in zip(shaken.truth(i), still.truth(i)):
            if a.distance_m > 400:  # far feet move with the horizon, by the offset
                assert a.foot[1] - b.foot[1] == pytest.approx(offsets[i], abs=0.02)
    # the rendered picture moved too: the near rails' rows with it
    rows = np.arange(300.0, 450.0, 10.0)
    left = shaken.rails(3).u_at(rows)[0]
    expected = still.rails(3).u_at(rows - offsets[3])[0]
    assert np.abs(left - expected).max() < 0.05


def test_vibration_has_a_low_frequency_sway_and_roll_jitter(clean_scenario):
    scn = clean_scenario("approach", duration_s=8.0, camera={"vibration": {"random_deg": 0.0, "sway_deg": 0.03, "sway_hz": 1.0, "roll_deg": 0.02}})
    r = Renderer(scn)
    pitch, roll = np.degrees(r._pitch), np.degrees(r._roll)
    assert pitch.std() == pytest.approx(0.03, rel=0.35)
    # a sway: neighbouring frames (40 ms apart) nearly alike, unlike white jitter
    assert np.corrcoef(pitch[:-1], pitch[1:])[0, 1] > 0.9
    assert roll.std() == pytest.approx(0.02, rel=0.2) and abs(np.corrcoef(roll[:-1], roll[1:])[0, 1]) < 0.2
    # a frame's jitter depends on its time alone, not on how long the recording is
    shorter = Renderer(scn.with_overrides(duration_s=2.0))
    assert np.array_equal(shorter._pitch, r._pitch[: shorter.frame_count])


def test_moving_frames_are_the_same_in_any_order(clean_scenario):
    """A moving camera's frames are shaded from tables filled as frames ask for them (sleeper
    phases): a frame does not depend on which frames came before."""
    small = {"noise_k": 0.05, "image_size": [320, 240], "fx": 2100}
    scn = clean_scenario("approach", duration_s=8.0, camera=small)
    order = (10, 11, 160, 37)
    forward = Renderer(scn)
    frames = {i: forward.frame(i).image for i in order}
    backward = Renderer(scn)
    assert all(np.array_equal(backward.frame(i).image, frames[i]) for i in order[::-1])
    assert not np.array_equal(frames[10], frames[11])  # the scene moved


def test_a_train_that_would_run_off_the_track_is_a_one_line_error(tmp_path):
    path = tmp_path / "short.yaml"
    path.write_text("train: {speed_kmh: 100, start_m: 0}\nduration_s: 60\ntrack: {visible_length_m: 1000}\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value).count("\n") == 0 and "train" in str(info.value) and "visible_length_m" in str(info.value)
    result = CliRunner().invoke(cli, ["synth", str(path), "-o", str(tmp_path / "out")])
    assert result.exit_code == 2 and "short.yaml" in result.output
    with pytest.raises(ValueError):
        Scenario.model_validate({"train": {"speed_kmh": -5}})
