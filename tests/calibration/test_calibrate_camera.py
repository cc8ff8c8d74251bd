"""`fuzzyh-batch calibrate-camera`: a calibration from a camera model (camera file, ROS
CameraInfo plus mounting, OpenLABEL stream) instead of surveyed rail marks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from support_openlabel import CameraStream, LabelledFrame, Thing, rotation_base, write_openlabel

from fuzzyh_batch.calibration import calibrate, load_calibration
from fuzzyh_batch.cli.main import cli
from fuzzyh_batch.synth import Renderer, load_scenario

CAMERA_KEYS = ("image_size", "fx", "fy", "cx", "cy", "k1", "k2", "height_m", "pitch_deg", "roll_deg", "yaw_deg", "lateral_m")
OSDAR23 = Path(__file__).resolve().parents[1] / "data" / "osdar23" / "1_calibration_1.1_labels_excerpt.json"
STRAIGHT_LEVEL = {"profile": [{"from_m": 0, "grade_pct": 0}], "curve": None, "visible_length_m": 1100}


def camera_file(path: Path, camera: dict) -> Path:
    path.write_text(yaml.safe_dump({k: v for k, v in camera.items() if v is not None}))
    return path


def run_cli(*args) -> tuple[int, str]:
    result = CliRunner().invoke(cli, [str(a) for a in args])
    return result.exit_code, result.output


def calibrate_camera(tmp_path: Path, *args) -> dict:
    out = tmp_path / "cal.yaml"
    code, text = run_cli("calibrate-camera", *args, "-o", out)
    assert code == 0, text
    return load_calibration(out)


def relative_difference(a, b, distances_m: np.ndarray, uv: np.ndarray) -> float:
    """Largest |d_a - d_b| / d over image points uv of track points at distances_m, every
    matrix of a (the same names in b)."""
    worst = 0.0
    for name, m in a.matrices.items():
        da = m.distance(a.to_ideal(uv))
        db = b.matrices[name].distance(b.to_ideal(uv))
        worst = max(worst, float(np.max(np.abs(da - db) / distances_m)))
    return worst


@pytest.mark.parametrize("name", ["paper-site", "angled-camera", "hilly"])
def test_a_scenarios_camera_gives_the_matrices_of_its_marks(tmp_path, name):
    """The scenario's own camera block (hilly: with lens distortion), on the scenario's track
    made straight and level, against `calibrate` on the rail marks the generator draws:
    the distances the matrices give over 400-950 m, on and beside the track, agree within
    0.1 % (undistorted: to rounding; hilly: 0.018 %, the marks' homography bending with the
    lens, while the camera's calibration undistorts and is exact)."""
    scenario = load_scenario(name).with_overrides(track=STRAIGHT_LEVEL)
    renderer = Renderer(scenario)
    cam = scenario.camera.model_dump()
    from_camera = calibrate_camera(tmp_path, camera_file(tmp_path / "camera.yaml", {k: cam[k] for k in CAMERA_KEYS}))
    from_marks = calibrate(renderer.marks())
    assert list(from_camera.matrices) == list(from_marks.matrices) == ["H400-950", "H400-600", "H500-700", "H600-800", "H700-900", "H800-950"]
    d = np.tile(np.linspace(400.0, 950.0, 56), 3)
    x = np.repeat([0.0, -2.0, 2.0], 56)
    uv = renderer.project(np.c_[x, d, np.zeros_like(d)])
    difference = relative_difference(from_camera, from_marks, d, uv)
    assert difference < 1e-3
    exact = max(float(np.max(np.abs(m.distance(from_camera.to_ideal(uv)) - d) / d)) for m in from_camera.matrices.values())
    assert exact < 1e-9
    if scenario.camera.k1 == 0:
        assert difference < 1e-9
    else:
        assert from_camera.corrects_distortion and 1e-5 < difference < 3e-4
    assert from_camera.focal_px() == pytest.approx(scenario.camera.focal[1])


def test_calibration_file_keeps_the_camera_and_its_marks_are_where_the_lens_shows_them(tmp_path):
    scenario = load_scenario("hilly").with_overrides(track=STRAIGHT_LEVEL)
    cam = scenario.camera.model_dump()
    cal = calibrate_camera(tmp_path, camera_file(tmp_path / "camera.yaml", {k: cam[k] for k in CAMERA_KEYS}))
    assert cal.camera.k1 == -2.5 and cal.camera.k2 == 8.0 and cal.camera.height_m == 3.5
    marks = Renderer(scenario).marks()
    seen = {m.distance_m: m for m in marks.marks}
    for m in cal.marks.marks:  # the distorted image points of the rails, as the generator draws them
        assert np.allclose(m.left, seen[m.distance_m].left, atol=1e-6) and np.allclose(m.right, seen[m.distance_m].right, atol=1e-6)
    # every 50 m to 1000 m that the generator's camera sees
    assert [m.distance_m for m in cal.marks.marks] == [d for d in sorted(seen) if d <= 1000 and d % 50 == 0]
    # a calibration from marks has no camera block and corrects nothing
    plain = calibrate(marks)
    assert plain.camera is None and not plain.corrects_distortion and "camera" not in plain.to_dict()


def openlabel_camera(tmp_path: Path, **mount) -> tuple[Path, dict]:
    pitch, yaw, roll = mount.get("pitch", 2.2), mount.get("yaw", 0.4), mount.get("roll", -0.3)
    stream = CameraStream("ir_center", (640, 480), 3535.3, position=(0.09, mount.get("left", 0.22), 3.52),
                          rotation=rotation_base(pitch, yaw, roll), cx=320.1, cy=240.7)
    frames = [LabelledFrame(0, "1631441453.300465560", [Thing("person0001", "person", (400.0, 0.0, 0.875))])]
    path = write_openlabel(tmp_path / "labels.json", [stream], frames)
    equivalent = {"image_size": [640, 480], "fx": 3535.3, "cx": 320.1, "cy": 240.7, "height_m": 3.52,
                  "lateral_m": -mount.get("left", 0.22), "pitch_deg": pitch, "yaw_deg": yaw, "roll_deg": roll}
    return path, equivalent


def test_an_openlabel_stream_is_the_camera_its_extrinsics_describe(tmp_path):
    """OSDaR23's conventions: base x forward, y left, z up; the camera's axes x forward, y left,
    z up; a quaternion (x, y, z, w). The stream's calibration equals that of a camera file with
    the same numbers in this project's angles."""
    labels, equivalent = openlabel_camera(tmp_path)
    from_stream = calibrate_camera(tmp_path, "--openlabel", labels, "--stream", "ir_center")
    cam = from_stream.camera
    for key in ("pitch_deg", "yaw_deg", "roll_deg", "height_m", "lateral_m", "fx", "cx", "cy"):
        assert getattr(cam, key) == pytest.approx(equivalent[key], abs=1e-9), key
    (tmp_path / "b").mkdir()
    from_file = calibrate_camera(tmp_path / "b", camera_file(tmp_path / "camera.yaml", equivalent))
    for name, m in from_file.matrices.items():
        np.testing.assert_allclose(from_stream.matrices[name].H, m.H, rtol=1e-7)


def test_camera_info_yaml_plus_mounting(tmp_path):
    """A ROS CameraInfo as camera_calibration writes it, and as a ROS 2 message dump, with the
    mounting from options or a mounting file: the same calibration as the camera file."""
    base = {"image_size": [640, 480], "fx": 4500.0, "fy": 4498.0, "cx": 318.2, "cy": 241.9, "k1": -0.2, "k2": 0.5,
            "height_m": 3.5, "pitch_deg": 1.6, "roll_deg": 0.1, "yaw_deg": -0.2, "lateral_m": 0.3}  # fmt: skip
    reference = calibrate_camera(tmp_path, camera_file(tmp_path / "camera.yaml", base))
    k = [4500.0, 0.0, 318.2, 0.0, 4498.0, 241.9, 0.0, 0.0, 1.0]
    ost = {"image_width": 640, "image_height": 480, "camera_name": "thermal", "distortion_model": "plumb_bob",
           "camera_matrix": {"rows": 3, "cols": 3, "data": k},
           "distortion_coefficients": {"rows": 1, "cols": 5, "data": [-0.2, 0.5, 0.0, 0.0, 0.0]},
           "rectification_matrix": {"rows": 3, "cols": 3, "data": [1, 0, 0, 0, 1, 0, 0, 0, 1]}}  # fmt: skip
    dump = {"header": {"frame_id": "thermal"}, "height": 480, "width": 640, "distortion_model": "rational_polynomial",
            "d": [-0.2, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "k": k, "r": [1, 0, 0, 0, 1, 0, 0, 0, 1], "binning_x": 0}  # fmt: skip
    mounting = tmp_path / "mount.yaml"
    mounting.write_text(yaml.safe_dump({k: base[k] for k in ("height_m", "pitch_deg", "roll_deg", "yaw_deg", "lateral_m")}))
    for i, (info, how) in enumerate([(ost, ["--mounting", mounting]),
                                     (dump, ["--height-m", 3.5, "--pitch-deg", 1.6, "--roll-deg", 0.1, "--yaw-deg", -0.2, "--lateral-m", 0.3])]):  # fmt: skip
        (tmp_path / str(i)).mkdir()
        cal = calibrate_camera(tmp_path / str(i), camera_file(tmp_path / f"info{i}.yaml", info), *how)
        assert cal.camera == reference.camera
        for name, m in reference.matrices.items():
            np.testing.assert_allclose(cal.matrices[name].H, m.H, rtol=1e-12)


def test_real_osdar23_labels_project_as_the_camera_model_says():
    """On real OSDaR23 labels (an excerpt of sequence 1_calibration_1.1, frames 12 and 16):
    each person's cuboid centre, put through the camera model calibrate-camera reads from the
    stream, lands within 5 px of the centre of the person's labelled box: in the infrared
    cameras looking ahead and 9 degrees left (ir_left), and in the distorting high-resolution
    colour cameras. (In later frames of the sequence one person's cuboid lags its boxes by some
    20 px in every camera alike: the labels disagree there, so those frames are not used.)"""
    import raillabel

    from fuzzyh_batch.calibration.camera import CameraModel
    from fuzzyh_batch.labels.openlabel import stream_camera_keys

    scene = raillabel.load(OSDAR23)
    checked = set()
    for stream in ("ir_center", "ir_left", "rgb_center", "rgb_left"):
        camera = CameraModel(**stream_camera_keys(OSDAR23, stream))
        forward = scene.sensors[stream].extrinsics.pos.x
        for frame in scene.frames.values():
            cuboids = {a.object_id: a for a in frame.annotations.values() if isinstance(a, raillabel.format.Cuboid)}
            for box in frame.annotations.values():
                if not isinstance(box, raillabel.format.Bbox) or box.sensor_id != stream or box.object_id not in cuboids:
                    continue
                if scene.objects[box.object_id].type != "person":
                    continue
                c = cuboids[box.object_id].pos
                uv = camera.project([[-c.y, c.x - forward, c.z]])[0]  # base (x fwd, y left) -> world (x right, y fwd)
                assert np.hypot(uv[0] - box.pos.x, uv[1] - box.pos.y) < 5.0, (stream, scene.objects[box.object_id].name)
                checked.add((stream, scene.objects[box.object_id].name))
    assert len(checked) >= 5 and {s for s, _ in checked} == {"ir_center", "ir_left", "rgb_center", "rgb_left"}
    ir = CameraModel(**stream_camera_keys(OSDAR23, "ir_center"))
    assert ir.pitch_deg == pytest.approx(2.79, abs=0.01) and ir.height_m == pytest.approx(3.5171)
    assert CameraModel(**stream_camera_keys(OSDAR23, "ir_left")).yaw_deg == pytest.approx(-9.4, abs=0.1)  # looks left


IMPOSSIBLE = [
    ({"fx": 0}, "camera.yaml: fx: Input should be greater than 0"),
    ({"fy": -3000}, "camera.yaml: fy: Input should be greater than 0"),
    ({"height_m": 0}, "camera.yaml: height_m: Input should be greater than 0"),
    ({"height_m": None}, "camera.yaml: height_m: Field required"),
    ({"image_size": [8, 8]}, "camera.yaml: image_size: Value error, image_size must be at least 16x16 pixels"),
    ({"focal": 5000}, "camera.yaml: focal: Extra inputs are not permitted"),
    ({"pitch_deg": -4}, "camera.yaml: pitch_deg: the horizon of the rail plane is at row 589, below the 640x480 image"),
    ({"pitch_deg": 6}, "camera.yaml: the 400 m mark falls outside the 640x480 image"),
    ({"cy": 900}, "camera.yaml: pitch_deg: the horizon of the rail plane is at row 725, below the 640x480 image"),
    ({"yaw_deg": 120}, "camera.yaml: yaw_deg/pitch_deg: the optical axis does not point along the track"),
    ({"roll_deg": 175}, "camera.yaml: roll_deg: 175 degrees turns the image upside down"),
    ({"k1": -4000}, "camera.yaml: k1/k2/p1/p2/k3: the lens distortion does not invert at the"),
]


@pytest.mark.parametrize("change, message", IMPOSSIBLE)
def test_an_impossible_camera_is_one_line_naming_the_file_and_key(tmp_path, change, message):
    camera = {"image_size": [640, 480], "fx": 5000.0, "height_m": 3.5, "pitch_deg": 2.0}
    camera.update(change)
    out = tmp_path / "cal.yaml"
    code, text = run_cli("calibrate-camera", camera_file(tmp_path / "camera.yaml", camera), "-o", out)
    assert code == 2, text
    assert text.startswith("error: ") and text.count("\n") == 1, text
    assert message in text, text
    assert not out.exists()


def test_impossible_sources_are_one_line_each(tmp_path):
    labels, _ = openlabel_camera(tmp_path)
    info = camera_file(tmp_path / "info.yaml", {"image_width": 640, "image_height": 480, "camera_matrix": {"data": [4500, 0, 320, 0, 4500, 240, 0, 0, 1]}})
    fisheye = camera_file(tmp_path / "fish.yaml", {"width": 640, "height": 480, "K": [4500, 0, 320, 0, 4500, 240, 0, 0, 1], "distortion_model": "equidistant", "D": [0.1, 0, 0, 0]})
    cases = [
        (["--openlabel", labels, "--stream", "rgb_left"], "labels.json: stream 'rgb_left': no such stream; camera streams: ir_center"),
        (["--openlabel", labels, "--stream", "lidar"], "labels.json: stream 'lidar' is a lidar, not a camera"),
        ([info], "info.yaml: height_m: a CameraInfo file has no mounting; give the mounting"),
        ([fisheye, "--height-m", 3], "fish.yaml: distortion_model: 'equidistant' is not supported"),
        ([info, "--height-m", -1], "info.yaml: height_m: Input should be greater than 0"),
        ([tmp_path / "missing.yaml"], "missing.yaml: cannot read camera"),
        ([info, "--height-m", 3, "--distance", -50], "info.yaml: mark distances must be positive numbers of metres, got -50"),
    ]
    for args, message in cases:
        code, text = run_cli("calibrate-camera", *args, "-o", tmp_path / "cal.yaml")
        assert code == 2 and text.count("\n") == 1 and message in text, (args, text)
    code, text = run_cli("calibrate-camera", "-o", tmp_path / "cal.yaml")
    assert code == 2 and "give either a CAMERA file or --openlabel FILE" in text


def test_the_lens_model_inverts_and_matches_the_generators():
    """OpenCV's model with all five coefficients: undistort(project(p)) is the ideal point; with
    k1 and k2 only it is the scenario generator's lens."""
    from fuzzyh_batch.calibration.camera import CameraModel
    from fuzzyh_batch.synth.camera import Camera

    lens = CameraModel(image_size=(640, 480), fx=900.0, fy=905.0, cx=322.0, cy=236.5, k1=-0.3, k2=0.12, p1=0.002,
                       p2=-0.001, k3=-0.02, height_m=2.0, pitch_deg=8.0, yaw_deg=5.0, roll_deg=-2.0, lateral_m=0.7)  # fmt: skip
    rng = np.random.default_rng(3)
    points = np.c_[rng.uniform(-15, 15, 300), rng.uniform(20, 200, 300), rng.uniform(0, 3, 300)]
    seen, ideal = lens.project(points), lens.project(points, distort=False)
    inside = (np.abs(seen[:, 0] - 320) < 320) & (np.abs(seen[:, 1] - 240) < 240)
    assert inside.sum() > 100 and np.abs(seen - ideal)[inside].max() > 5  # a strong lens
    np.testing.assert_allclose(lens.undistort(seen[inside]), ideal[inside], atol=1e-9)
    radial = lens.model_copy(update={"p1": 0.0, "p2": 0.0, "k3": 0.0})
    synth = Camera(900.0, 905.0, 322.0, 236.5, -0.3, 0.12, radial.position, radial.rotation)
    np.testing.assert_allclose(radial.project(points), synth.project(points), atol=1e-9)


def test_without_raillabel_openlabel_says_how_to_install_it(tmp_path, monkeypatch):
    import sys

    labels, _ = openlabel_camera(tmp_path)
    monkeypatch.setitem(sys.modules, "raillabel", None)  # as if it were not installed
    code, text = run_cli("calibrate-camera", "--openlabel", labels, "--stream", "ir_center", "-o", tmp_path / "cal.yaml")
    assert code == 2 and text.count("\n") == 1
    assert "reading OpenLABEL needs the raillabel package: pip install 'fuzzyh-batch[openlabel]'" in text
