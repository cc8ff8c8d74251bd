"""Every viewer output through the real commands: synth -> calibrate -> run (csv, mcap, rosbag2,
video) -> report --truth; what each file holds matches the run."""

from __future__ import annotations

import csv
import json

import cv2
import pytest
from click.testing import CliRunner
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from fuzzyh_batch.cli.main import cli

PIPELINE = """\
name: outputs-e2e
reader: {use: synthetic, scenario: paper-site, duration_s: 0.5}
detector: {use: hotspot}
rails: {use: static, calibration: calibration.yaml}
estimators:
  - {use: homography, name: H400-950, calibration: calibration.yaml, matrix: H400-950}
  - {use: fuzzyh, calibration: calibration.yaml}
writers:
  - {use: csv}
  - {use: mcap, calibration: calibration.yaml}
  - {use: rosbag2}
  - {use: video, estimators_in_labels: [fuzzyh]}
output: run/
"""


@pytest.mark.e2e
def test_run_writes_every_output_and_the_report_reads_them(tmp_path):
    runner = CliRunner()
    result = runner.invoke(cli, ["-q", "synth", "paper-site", "-o", str(tmp_path / "scn"), "--duration", "0.5",
                                 "--format", "truth", "--format", "marks"])  # fmt: skip
    assert result.exit_code == 0, result.output
    result = runner.invoke(cli, ["calibrate", str(tmp_path / "scn" / "marks.yaml"), "-o", str(tmp_path / "calibration.yaml")])
    assert result.exit_code == 0, result.output
    (tmp_path / "p.yaml").write_text(PIPELINE)
    for _ in range(2):  # a second run replaces every output of the first
        result = runner.invoke(cli, ["-q", "run", str(tmp_path / "p.yaml")])
        assert result.exit_code == 0, result.output

    run = tmp_path / "run"
    (entry,) = json.loads((run / "manifest.json").read_text())["recordings"]
    rec = entry["recording"]
    assert entry["status"] == "ok"
    assert sorted(p.split("/")[-1] for p in entry["outputs"]) == sorted([f"{rec}.csv", f"{rec}.mcap", f"{rec}.layout.json", f"{rec}_ros2.mcap", f"{rec}.mp4"])
    with open(run / f"{rec}.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    frames = entry["frames_read"]
    assert frames == 30 and len(rows) == entry["detections"] > 0

    with open(run / f"{rec}.mcap", "rb") as f:
        reader = make_reader(f)
        stats = reader.get_summary().statistics
        counts = {c.topic: stats.channel_message_counts[c.id] for c in reader.get_summary().channels.values()}
        distances = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/distances"])]
    assert counts == {"/camera/image": frames, "/camera/annotations": frames, "/distances": len(rows), "/calibration": 1, "/camera/pitch": frames}
    # the static finder's rails are the calibration's marks: no measurement of the camera's pitch
    assert all(row["pitch_offset_px"] == "" for row in rows) and entry["pitch"] == {"from_marks": frames}
    # the mcap's distances are the csv's, row by row (keys made path-safe)
    for row, msg in zip(rows, distances):
        assert (int(row["frame"]), int(row["object"])) == (msg["frame"], msg["object"])
        assert msg["distance_m"]["H400_950"] == pytest.approx(float(row["distance_H400-950"]), abs=1e-3)

    with AnyReader([run / f"{rec}_ros2.mcap"]) as reader:
        per_topic = {c.topic: c.msgcount for c in reader.connections}
    assert per_topic == {"/camera/image/compressed": frames, "/camera/annotations": frames, "/distances": frames}

    video = cv2.VideoCapture(str(run / f"{rec}.mp4"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == frames and video.get(cv2.CAP_PROP_FPS) == pytest.approx(60.0)
    video.release()

    result = runner.invoke(cli, ["report", str(run), "--truth", str(tmp_path / "scn" / "truth.csv"), "-o", str(tmp_path / "rep")])
    assert result.exit_code == 0, result.output
    metrics = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert metrics["detection"]["detection_count"] == len(rows)
    assert metrics["detection"]["recall"] > 0.5
    assert set(metrics["accuracy"]) == {"H400-950", "fuzzyh"}
    assert metrics["accuracy"]["fuzzyh"]["n"] > 0
