"""Which recordings the inputs of a pipeline name, through the reader's idea of a recording."""

from __future__ import annotations

import cv2
import numpy as np

from fuzzyh_batch.pipeline import build_pipeline
from fuzzyh_batch.runner import discover_recordings


def pipeline_over(tmp_path, reader: str, inputs: list[str]):
    data = {"inputs": inputs, "reader": {"use": reader, "fps": 10} if reader == "images" else {"use": reader},
            "detector": {"use": "hotspot"}}
    return build_pipeline(data, source="p.yaml", base_dir=tmp_path)


def test_a_glob_of_frames_is_one_recording_for_the_images_reader(tmp_path):
    frames = tmp_path / "night1"
    frames.mkdir()
    for i in range(3):
        cv2.imwrite(str(frames / f"f{i}.png"), np.zeros((4, 4), np.uint8))
    refs = discover_recordings(pipeline_over(tmp_path, "images", ["night1/*.png"]))
    assert len(refs) == 1 and refs[0].id == "night1"


def test_a_glob_of_videos_is_one_recording_per_file_and_names_stay_unique(tmp_path, video_factory):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    video_factory("a/run.mkv", frames=1)
    video_factory("b/run.mkv", frames=1)
    video_factory("a/other.mkv", frames=1)
    refs = discover_recordings(pipeline_over(tmp_path, "video", ["*/*.mkv", "a"]))
    assert [r.id for r in refs] == ["other", "a_run", "b_run"]


def test_same_name_in_one_folder_is_told_apart_by_the_file_ending(tmp_path, video_factory):
    (tmp_path / "v").mkdir()
    video_factory("v/run.mkv", frames=1)
    video_factory("v/run.mp4", frames=1)
    refs = discover_recordings(pipeline_over(tmp_path, "video", ["v"]))
    assert [r.id for r in refs] == ["run_mkv", "run_mp4"]
