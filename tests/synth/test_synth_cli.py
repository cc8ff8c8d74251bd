"""`fuzzyh-batch synth`: every output file, read back with the tools a user would use."""

import csv

import cv2
import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from fuzzyh_batch.calibration.marks import load_marks
from fuzzyh_batch.cli.main import cli
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.synth.export import TRUTH_COLUMNS


def read_bag_images(path):
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        out = []
        for conn, stamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            dtype = np.uint16 if msg.encoding == "mono16" else np.uint8
            out.append((conn.topic, msg.encoding, stamp, np.frombuffer(msg.data, dtype=dtype).reshape(msg.height, msg.width)))
        return out


@pytest.mark.e2e
def test_synth_writes_video_bags_truth_and_marks(tmp_path):
    result = CliRunner().invoke(cli, ["-q", "synth", "hilly", "-o", str(tmp_path), "--duration", "0.1", "--seed", "9"])
    assert result.exit_code == 0, result.output
    scn = load_scenario("hilly").with_overrides(duration_s=0.1, seed=9)
    r = Renderer(scn)
    frames = list(r)

    with open(tmp_path / "truth.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    header = "recording,frame,timestamp_s,object,distance_m,lateral_m,x1,y1,x2,y2,foot_u,foot_v,pitch_offset_px"
    assert rows[0] == TRUTH_COLUMNS == header.split(",")
    body = rows[1:]
    assert len(body) == sum(len(r.truth(i)) for i in range(r.frame_count)) == 6 * 5
    first = r.truth(0)[0]
    assert body[0][:6] == ["hilly", "0", "0.000000", str(first.object_id), f"{first.distance_m:.4f}", f"{first.lateral_m:.4f}"]
    assert float(body[0][11]) == pytest.approx(first.foot[1], abs=1e-4)
    # hilly's mount vibrates: each frame's pitch offset, in truth.csv and per frame in camera.csv
    assert float(body[0][12]) == pytest.approx(r.pitch_offset_px(0), abs=1e-4) and abs(r.pitch_offset_px(0)) > 0.01
    with open(tmp_path / "camera.csv", newline="") as fh:
        camera = list(csv.reader(fh))
    assert camera[0] == ["recording", "frame", "timestamp_s", "chainage_m", "pitch_offset_px"]
    assert [float(row[4]) for row in camera[1:]] == pytest.approx([r.pitch_offset_px(i) for i in range(6)], abs=1e-4)

    marks = load_marks(tmp_path / "marks.yaml")
    assert marks.image_size == (640, 480) and {400.0, 950.0} <= set(marks.distances)
    assert marks.at(950).left[1] == pytest.approx(r.marks().at(950).left[1], abs=1e-4)

    cap = cv2.VideoCapture(str(tmp_path / "hilly.mp4"))
    decoded = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        decoded.append(img[..., 0])
    assert len(decoded) == 6
    assert np.abs(decoded[3].astype(int) - frames[3].image).mean() < 3  # lossy, but the same picture

    for bag in (tmp_path / "hilly_ros2", tmp_path / "hilly.bag"):
        msgs = read_bag_images(bag)
        assert len(msgs) == 6
        topic, encoding, stamp, pixels = msgs[2]
        assert (topic, encoding) == ("/thermal/image_raw", "mono16")
        assert np.array_equal(pixels, frames[2].raw)  # lossless radiometric counts
        assert msgs[3][2] - stamp == frames[3].timestamp_ns - frames[2].timestamp_ns

    preview = cv2.imread(str(tmp_path / "hilly_preview.png"))
    assert preview.shape[0] == 960 and preview.shape[1] > 1280  # the frame at 2x and the far track enlarged
    x1, y1, x2, y2 = r.truth(0)[0].box
    box_edge = preview[int(round(y1 * 2)) : int(round(y2 * 2)), int(round(x1 * 2)) - 1 : int(round(x1 * 2)) + 1]
    assert (box_edge[..., 1] > 200).any() and (box_edge[..., 0] < 100).any()  # green truth box drawn there

    saved = yaml.safe_load((tmp_path / "scenario.yaml").read_text())
    assert saved["seed"] == 9 and saved["duration_s"] == 0.1
    assert load_scenario(tmp_path / "scenario.yaml") == scn  # renders the same footage again
    assert "hilly.mp4" in result.output


@pytest.mark.e2e
def test_synth_writes_only_the_chosen_formats_of_an_8_bit_scenario(tmp_path):
    args = ["-q", "synth", "paper-site", "-o", str(tmp_path), "--duration", "0.05", "--format", "mcap", "--format", "mkv"]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["paper-site.mkv", "paper-site_ros2", "scenario.yaml"]
    frames = list(Renderer(load_scenario("paper-site").with_overrides(duration_s=0.05)))
    msgs = read_bag_images(tmp_path / "paper-site_ros2")
    assert [m[1] for m in msgs] == ["mono8"] * 3
    assert np.array_equal(msgs[0][3], frames[0].image)
    cap = cv2.VideoCapture(str(tmp_path / "paper-site.mkv"))
    for frame in frames:  # the lossless video holds every pixel as rendered
        ok, img = cap.read()
        assert ok and np.array_equal(img[..., 0], frame.image)


def test_unknown_scenario_is_a_one_line_error(tmp_path):
    result = CliRunner().invoke(cli, ["synth", "nowhere", "-o", str(tmp_path)])
    assert result.exit_code == 2
    assert result.output.strip().splitlines() == [
        "error: unknown scenario 'nowhere': not a file, and the shipped scenarios are angled-camera, approach, approach-hilly, curved, hilly, night-noisy, paper-site"
    ]
