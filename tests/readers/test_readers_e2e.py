"""The readers inside a real batch run: a folder of bags, one good, one cut, one with a bad
frame, one without any image topic; a folder of 16-bit frames."""

import csv
import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from fuzzyh_batch.pipeline import load_pipeline
from fuzzyh_batch.readers.bagwriter import write_image_bag
from fuzzyh_batch.runner import run_batch

DATA = Path(__file__).resolve().parents[1] / "data"

PIPELINE = """
name: readers-e2e
inputs: ["{inputs}"]
reader: {{use: {reader}, {extra} normalize: {{agc: fixed, low: 7000, high: 8000}}}}
detector: {{use: threshold, level: 128}}
estimators:
  - {{use: focal, name: f1000, focal_px: 1000}}
writers:
  - {{use: csv}}
output: out
"""


def warm_box_frames(n: int, shape=(120, 160)):
    """16-bit frames at 7000 counts with a warm (7900) box moving right by 4 px a frame."""
    for i in range(n):
        image = np.full(shape, 7000, np.uint16)
        image[40:80, 20 + 4 * i : 40 + 4 * i] = 7900
        yield image


def rows(path: Path):
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.e2e
def test_batch_over_a_folder_of_bags(tmp_path, test_plugins):
    bags = tmp_path / "bags"
    bags.mkdir()
    write_image_bag(bags / "good.bag", warm_box_frames(6), storage="ros1", encoding="mono16")
    cut = write_image_bag(bags / "cut", warm_box_frames(10), storage="mcap", encoding="mono16")
    mcap = next(cut.glob("*.mcap"))
    with mcap.open("r+b") as f:
        f.truncate(mcap.stat().st_size // 2)
    shutil.copy(DATA / "rosbag1" / "rosbagjs_example-lz4.bag", bags / "turtles.bag")
    shutil.copytree(DATA / "rosbag2" / "test_bag_sqlite3", bags / "malformed")
    pipeline_file = tmp_path / "pipeline.yaml"
    pipeline_file.write_text(PIPELINE.format(inputs="bags", reader="rosbag", extra="topic: /camera/image,"))
    result = run_batch(load_pipeline(pipeline_file))
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    entries = {e["recording"]: e for e in manifest["recordings"]}
    assert set(entries) == {"good", "cut", "turtles", "malformed"}

    good = entries["good"]
    assert good["status"] == "ok" and good["frames_read"] == 6 and good["frames_skipped"] == 0
    detections = rows(tmp_path / "out" / "good.csv")
    assert [int(r["frame"]) for r in detections] == list(range(6))
    for r in detections:  # the warm box found where it was drawn
        i = int(r["frame"])
        assert abs(float(r["x1"]) - (20 + 4 * i)) <= 1 and abs(float(r["y2"]) - 80) <= 1

    cut_entry = entries["cut"]
    assert cut_entry["status"] == "partial" and cut_entry["partial_reason"]
    assert 2 <= cut_entry["frames_read"] < 10

    turtles = entries["turtles"]
    assert turtles["status"] == "failed"
    assert "/camera/image" in turtles["error"] and "/turtle1/pose" in turtles["error"]

    # the rosbags-rs bag has no /camera/image: failed, naming its image topics
    assert entries["malformed"]["status"] == "failed"
    assert "/test/sensor_msgs/image" in entries["malformed"]["error"]
    assert result.exit_code == 1


@pytest.mark.e2e
def test_batch_counts_skipped_frames_in_the_manifest(tmp_path, test_plugins):
    shutil.copytree(DATA / "rosbag2" / "test_bag_mcap", tmp_path / "bags" / "malformed")
    pipeline_file = tmp_path / "pipeline.yaml"
    pipeline_file.write_text(PIPELINE.format(inputs="bags", reader="rosbag", extra="topic: /test/sensor_msgs/image,"))
    run_batch(load_pipeline(pipeline_file))
    entry = json.loads((tmp_path / "out" / "manifest.json").read_text())["recordings"][0]
    assert entry["status"] == "ok" and entry["frames_read"] == 0
    assert entry["skipped_reasons"] == {"data_size_mismatch": 2} and entry["frames_skipped"] == 2


@pytest.mark.e2e
def test_batch_over_a_folder_of_16_bit_frames(tmp_path, test_plugins):
    frames = tmp_path / "frames" / "run7"
    frames.mkdir(parents=True)
    for i, image in enumerate(warm_box_frames(5)):
        cv2.imwrite(str(frames / f"f{i}.png"), image)
    pipeline_file = tmp_path / "pipeline.yaml"
    pipeline_file.write_text(PIPELINE.format(inputs="frames", reader="images", extra="fps: 60,"))
    result = run_batch(load_pipeline(pipeline_file))
    assert result.exit_code == 0
    detections = rows(tmp_path / "out" / "run7.csv")
    assert [int(r["frame"]) for r in detections] == list(range(5))
    assert [round(float(r["timestamp_s"]) * 60) for r in detections] == list(range(5))
