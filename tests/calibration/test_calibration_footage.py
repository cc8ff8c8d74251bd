"""Rail marks from footage of people standing at known distances (`calibrate-footage`), run
with real stages: the synthetic reader, the hotspot detector and the static rail finder."""

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from fuzzyh_batch.calibration import load_calibration, load_marks
from fuzzyh_batch.calibration.footage import extend_rails, load_stand_points
from fuzzyh_batch.cli.main import cli
from fuzzyh_batch.errors import CalibrationError
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.types import Rails

# One or two people at a time standing on the track centre line; nobody at t = 2.1 s.
SCENARIO = """
name: calibration-day
description: people standing between the rails at known distances, one window each
duration_s: 2.2
seed: 3
camera: {image_size: [640, 480], fx: 5000, height_m: 3.5, pitch_deg: 2.0, fps: 10, bit_depth: 8,
         noise_k: 0.08, fixed_pattern_k: 0.05, blur_px: 0.4}
track: {gauge_m: 1.435, visible_length_m: 1100, profile: [{from_m: 0, grade_pct: 0}]}
scene:
  temperatures_c: {sky_zenith: -25, sky_horizon: -3, ground: 4, ballast: 6.5, sleepers: 5, rails: 0.5, atmosphere: 2}
  ground_texture_k: 1.2
  attenuation_length_m: 6000
  display_range_c: [-15, 35]
people:
  - {id: 1, height_m: 1.75, width_m: 0.5, temperature_c: 28, trajectory: [{t: 0.0, distance_m: 400, lateral_m: 0}, {t: 0.4, distance_m: 400, lateral_m: 0}]}
  - {id: 2, height_m: 1.75, width_m: 0.5, temperature_c: 28, trajectory: [{t: 0.0, distance_m: 700, lateral_m: 0}, {t: 0.4, distance_m: 700, lateral_m: 0}]}
  - {id: 3, height_m: 1.75, width_m: 0.5, temperature_c: 28, trajectory: [{t: 0.5, distance_m: 600, lateral_m: 0}, {t: 0.9, distance_m: 600, lateral_m: 0}]}
  - {id: 4, height_m: 1.75, width_m: 0.5, temperature_c: 28, trajectory: [{t: 1.0, distance_m: 800, lateral_m: 0}, {t: 1.4, distance_m: 800, lateral_m: 0}]}
  - {id: 5, height_m: 1.75, width_m: 0.5, temperature_c: 28, trajectory: [{t: 1.5, distance_m: 950, lateral_m: 0}, {t: 1.9, distance_m: 950, lateral_m: 0}]}
"""

POINTS = "frame,distance_m\n2,400\n2,700\n3,700\n3,400\n7,600\n8,600\n12,800\n13,800\n17,950\n18,950\n"


@pytest.fixture
def site(tmp_path):
    """A pipeline over the scenario: static rails through two far-apart marks (a static camera
    whose rails are known), the hotspot detector looking closer along the far track."""
    (tmp_path / "scn.yaml").write_text(SCENARIO)
    renderer = Renderer(load_scenario(tmp_path / "scn.yaml"))
    renderer.marks([300, 1000]).save(tmp_path / "rails.yaml")
    (tmp_path / "pipe.yaml").write_text(
        yaml.safe_dump(
            {
                "reader": {"use": "synthetic", "scenario": "scn.yaml"},
                "detector": {"use": "hotspot", "long_range": {"mode": "rails"}},
                "rails": {"use": "static", "calibration": "rails.yaml"},
                "estimators": [{"use": "homography", "calibration": "not-yet.yaml"}],
            }
        )
    )
    (tmp_path / "points.csv").write_text(POINTS)
    return tmp_path, renderer


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.mark.e2e
def test_people_at_known_distances_become_rail_marks(site):
    folder, renderer = site
    result = run("calibrate-footage", folder / "pipe.yaml", folder / "points.csv", "-o", folder / "marks.yaml",
                 "--calibration", folder / "cal.yaml")
    assert result.exit_code == 0, result.output
    marks = load_marks(folder / "marks.yaml")
    assert marks.distances.tolist() == [400, 600, 700, 800, 950]
    truth = renderer.marks(marks.distances)
    for got, want in zip(marks.marks, truth.marks):
        # The foot row is the box's bottom edge: within a pixel of the true foot row ...
        assert abs(got.left[1] - want.left[1]) < 1.0
        # ... and the rail points are the rails at that row (static rails are exact here).
        rails = renderer.rails()
        np.testing.assert_allclose([got.left[0], got.right[0]], np.ravel(rails.u_at(got.left[1])), atol=0.05)
    # Two rows per frame in the printed table (frame 2 had two people: lowest foot = 400 m).
    lines = result.output.splitlines()
    frame2 = [line.split() for line in lines if line.split()[:1] == ["2"]]
    assert [float(r[1]) for r in frame2] == [400, 700] and float(frame2[0][3]) > float(frame2[1][3])
    # The calibration made from it: within 3 % over 400..950 m (detector boxes are whole pixels).
    cal = load_calibration(folder / "cal.yaml")
    d = np.linspace(400, 950, 12)
    uv = renderer.project(np.c_[np.zeros_like(d), d, np.zeros_like(d)])
    assert np.max(np.abs(cal.full_range.distance(uv) - d) / d) < 0.03


@pytest.mark.e2e
def test_footage_errors_name_the_frame(site):
    folder, _ = site
    (folder / "empty.csv").write_text("frame,distance_m\n21,500\n")
    result = run("calibrate-footage", folder / "pipe.yaml", folder / "empty.csv", "-o", folder / "m.yaml")
    assert result.exit_code == 2
    assert "frame 21: 0 person detection(s) on the track, need 1 (for 500 m)" in result.output
    (folder / "late.csv").write_text("frame,distance_m\n2,400\n99,500\n")
    result = run("calibrate-footage", folder / "pipe.yaml", folder / "late.csv", "-o", folder / "m.yaml")
    assert result.exit_code == 2 and "frame(s) not in the recording: 99" in result.output
    data = yaml.safe_load((folder / "pipe.yaml").read_text())
    data.pop("rails")
    (folder / "norails.yaml").write_text(yaml.safe_dump(data))
    result = run("calibrate-footage", folder / "norails.yaml", folder / "points.csv", "-o", folder / "m.yaml")
    assert result.exit_code == 2 and "calibrating from footage needs a rail finder" in result.output
    assert not (folder / "m.yaml").exists()


def test_stand_points_files(tmp_path):
    (tmp_path / "p.yaml").write_text("points:\n  - {frame: 3, distance_m: 400}\n  - {frame: 9, distance_m: 950.5}\n")
    assert [(p.frame, p.distance_m) for p in load_stand_points(tmp_path / "p.yaml")] == [(3, 400), (9, 950.5)]
    (tmp_path / "l.yaml").write_text("- {frame: 1, distance_m: 10}\n")
    assert len(load_stand_points(tmp_path / "l.yaml")) == 1
    (tmp_path / "p.csv").write_text("frame,distance_m\n4,500\n")
    assert load_stand_points(tmp_path / "p.csv")[0].frame == 4
    (tmp_path / "bad.csv").write_text("frame,distance_m\n4,500\n5,-1\n")
    with pytest.raises(CalibrationError, match=r"bad.csv: row 3: distance_m: Input should be greater than 0"):
        load_stand_points(tmp_path / "bad.csv")
    (tmp_path / "bad.yaml").write_text("points: [{frame: 1}]\n")
    with pytest.raises(CalibrationError, match=r"points\[0\]: distance_m: Field required"):
        load_stand_points(tmp_path / "bad.yaml")
    (tmp_path / "none.yaml").write_text("points: []\n")
    with pytest.raises(CalibrationError, match="expected a list of points"):
        load_stand_points(tmp_path / "none.yaml")


def test_extend_rails_continues_straight_rails_to_their_vanishing_point():
    level = {"profile": [{"from_m": 0, "grade_pct": 0}]}  # a plane: straight rails in the image
    renderer = Renderer(load_scenario("paper-site").with_overrides(track=level))
    full = renderer.rails()
    near = Rails(full.left[full.left[:, 1] >= 110], full.right[full.right[:, 1] >= 110], gauge_m=1.435)
    assert np.isnan(near.gauge_px(90.0))
    longer = extend_rails(near)
    v = np.array([83.5, 90.0, 100.0])
    np.testing.assert_allclose(longer.gauge_px(v), full.gauge_px(v), atol=0.02)
    # Beyond the rendered track too: on a flat track the gauge is linear in the row.
    k = (full.gauge_px(100.0) - full.gauge_px(90.0)) / 10
    assert longer.gauge_px(70.0) == pytest.approx(full.gauge_px(90.0) - 20 * k, abs=0.02)
    assert 0 < longer.gauge_px(longer.top_row) < 0.1  # stops just short of where they meet
