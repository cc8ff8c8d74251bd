"""Small real video files for tests."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
# the example out-of-tree plugin (from its source folder) and the suite's own test plugin
TEST_PLUGIN_PATHS = (ROOT / "plugins" / "fuzzyh-batch-threshold", Path(__file__).resolve().parent)


def box_at(index: int) -> tuple[int, int, int, int]:
    """The warm rectangle drawn in frame ``index`` of :func:`write_video`: x1, y1, x2, y2
    (x2, y2 exclusive pixel edges), moving right 4 px a frame and growing 1 px in height."""
    x1, y1 = 20 + 4 * index, 30
    return x1, y1, x1 + 10, y1 + 20 + index


def write_video(path: Path, frames: int = 8, fps: float = 25.0, size=(160, 120)) -> Path:
    """A real video file: a white rectangle (see :func:`box_at`) moving over a black frame,
    encoded losslessly (FFV1 in Matroska) so pixel values survive."""
    fourcc = "FFV1" if path.suffix == ".mkv" else "mp4v"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, size, isColor=False)
    assert writer.isOpened(), f"cannot write {path}"
    for i in range(frames):
        image = np.zeros((size[1], size[0]), np.uint8)
        x1, y1, x2, y2 = box_at(i)
        image[y1:y2, x1:x2] = 255
        writer.write(image)
    writer.release()
    return path


def make_video_run(tmp_path: Path, text: str, names=("a.mkv",), frames: int = 8, fps: float = 25.0) -> Path:
    """Videos ``names`` in ``tmp_path/videos`` and the pipeline ``text`` in
    ``tmp_path/pipeline.yaml`` (whose path is returned)."""
    videos = tmp_path / "videos"
    videos.mkdir(exist_ok=True)
    for name in names:
        write_video(videos / name, frames=frames, fps=fps)
    path = tmp_path / "pipeline.yaml"
    path.write_text(text)
    return path
