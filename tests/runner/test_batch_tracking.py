"""The runner with a tracker: a fresh tracker per recording, --jobs and --resume as without."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from support_video import make_video_run
from fuzzyh_batch.pipeline import load_pipeline
from fuzzyh_batch.runner import run_batch

PIPELINE = """
name: tracked
inputs: ["videos"]
reader: {use: video}
detector: {use: threshold, level: 128}
estimators:
  - {use: focal, name: f1000, focal_px: 1000}
tracker: {use: ground}
writers:
  - {use: csv}
output: out
"""


def make_run(tmp_path: Path) -> Path:
    return make_video_run(tmp_path, PIPELINE, ("a.mkv", "b.mkv"), frames=6)


def rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_each_recording_gets_a_fresh_tracker_and_jobs_give_the_same_files(tmp_path, test_plugins):
    path = make_run(tmp_path)
    serial = run_batch(load_pipeline(path, output=tmp_path / "serial"))
    parallel = run_batch(load_pipeline(path, output=tmp_path / "parallel"), jobs=2)
    assert serial.exit_code == parallel.exit_code == 0
    for name in ("a", "b"):
        for suffix in (".csv", ".tracks.csv"):
            assert (tmp_path / "serial" / f"{name}{suffix}").read_bytes() == (tmp_path / "parallel" / f"{name}{suffix}").read_bytes()
        # one moving rectangle: one track, numbered from 1 in every recording
        (track,) = rows(tmp_path / "serial" / f"{name}.tracks.csv")
        assert track["track"] == "1" and track["frames"] == "6"
        assert {r["track"] for r in rows(tmp_path / "serial" / f"{name}.csv")} == {"1"}
    entry = next(e for e in serial.entries if e["recording"] == "a")
    assert entry["tracks"] == 1 and sorted(Path(p).name for p in entry["outputs"]) == ["a.csv", "a.tracks.csv"]


def test_resume_with_a_tracker_skips_what_is_done(tmp_path, test_plugins):
    path = make_run(tmp_path)
    run_batch(load_pipeline(path))
    (tmp_path / "out" / "b.tracks.csv").unlink()  # an output missing: b is done again
    again = run_batch(load_pipeline(path), resume=True)
    assert again.skipped_resume == ["a"] and [e["recording"] for e in again.entries] == ["b"]
    assert (tmp_path / "out" / "b.tracks.csv").exists()
    # changing a tracker parameter changes the pipeline: everything is done again
    changed = run_batch(load_pipeline(path, overrides=["tracker.gate=20"]), resume=True)
    assert changed.skipped_resume == [] and len(changed.entries) == 2
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert manifest["effective_pipeline"]["tracker"]["gate"] == 20
