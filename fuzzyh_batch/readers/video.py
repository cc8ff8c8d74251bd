"""The `video` reader: recorded video files through OpenCV (mp4, avi, mkv, ...)."""

from __future__ import annotations

from pathlib import Path
from typing import Iterator, Literal

import cv2
import numpy as np
from pydantic import Field

from fuzzyh_batch.errors import RecordingError
from fuzzyh_batch.readers.common import FrameRangeParams, FrameSourceBase, recording_id
from fuzzyh_batch.types import Frame

VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".m4v", ".webm", ".mpg", ".mpeg", ".ts")


class VideoParams(FrameRangeParams):
    colour: Literal["auto", "mono", "bgr"] = Field(
        "auto",
        description="auto: grey videos (all channels equal in the first frame) give mono frames, others BGR; "
        "mono: always convert to grey; bgr: always keep three channels",
    )
    suffixes: list[str] = Field(
        list(VIDEO_SUFFIXES), description="file endings taken as videos when an input is a folder"
    )


class VideoReader:
    def __init__(self, params: VideoParams):
        self.params = params

    def recordings(self, path: Path) -> list[Path]:
        path = Path(path)
        if path.is_dir():
            wanted = {s.lower() for s in self.params.suffixes}
            return sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in wanted)
        return [path]

    def open(self, path: Path) -> "VideoSource":
        return VideoSource(Path(path), self.params)


class VideoSource(FrameSourceBase):
    def __init__(self, path: Path, params: VideoParams):
        super().__init__(recording_id(path), params)
        self.path = path
        if not path.is_file():
            raise RecordingError(f"{path}: no such video file")
        self._cap = cv2.VideoCapture(str(path))
        if not self._cap.isOpened():
            raise RecordingError(f"{path}: OpenCV cannot open this video (corrupt, or an unsupported container/codec)")
        count = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self._count = count if count > 0 else None
        fps = self._cap.get(cv2.CAP_PROP_FPS)
        self.fps = fps if fps and np.isfinite(fps) and fps > 0 else None

    @property
    def frame_count(self) -> int | None:
        return None if self._count is None else self.params.count(self._count)

    def _frames(self) -> Iterator[Frame]:
        cap, p = self._cap, self.params
        index = 0
        # Skip by grabbing, not seeking: seeking in compressed video lands on key frames.
        while index < p.start:
            if not cap.grab():
                return
            index += 1
        to_mono: bool | None = {"mono": True, "bgr": False}.get(p.colour)
        last_ns = -1
        while not p.done(index):
            ok, image = cap.read()
            if not ok:
                if self._count is not None and index < self._count - 1:
                    # the container promised more frames: the file is damaged from here on
                    self.partial = f"video ended at frame {index} of {self._count} (damaged or truncated)"
                return
            ns = int(round(cap.get(cv2.CAP_PROP_POS_MSEC) * 1e6))
            if ns <= last_ns and self.fps:  # containers without timestamps: derive from the rate
                ns = int(round(index * 1e9 / self.fps))
            last_ns = ns
            if image.ndim == 3:
                if to_mono is None:
                    to_mono = bool(np.array_equal(image[..., 0], image[..., 1]) and np.array_equal(image[..., 1], image[..., 2]))
                if to_mono:
                    image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
            yield Frame(self.recording, index, ns, image)
            index += 1
            for _ in range(p.stride - 1):  # grab without decoding the frames left out
                if p.done(index) or not cap.grab():
                    return
                index += 1

    def _close(self) -> None:
        self._cap.release()
