"""Small batch runs for the runner tests: a pipeline over real videos made in the test."""

from __future__ import annotations

from pathlib import Path

from support_video import make_video_run

PIPELINE = """
name: e2e
inputs: ["videos"]
reader: {use: video}
detector: {use: threshold, level: 128}
estimators:
  - {use: focal, name: f1000, focal_px: 1000}
  - {use: focal, name: f2000, focal_px: 2000, height_m: 1.8}
writers:
  - {use: csv}
output: out
"""
CORRUPT_VIDEO = b"\x1aE\xdf\xa3 this is not a video" * 50


def make_run(tmp_path: Path, names=("a.mkv",), frames=8, text=PIPELINE, corrupt=()) -> Path:
    """Videos ``names`` (and files ``corrupt`` that only look like videos) in tmp_path/videos,
    and the pipeline file ``text`` over them; returns the pipeline file."""
    path = make_video_run(tmp_path, text, names, frames)
    for name in corrupt:
        (tmp_path / "videos" / name).write_bytes(CORRUPT_VIDEO)
    return path
