"""The ``video`` writer: an annotated MP4 per recording, for watching a run in any player.

Each frame is drawn as 8-bit colour (16-bit frames stretched) with the rails, the boxes
(on-track objects red) and labels with the track id (with a tracker) and the chosen estimators'
distances, through OpenCV's
``VideoWriter``. The frame rate is a parameter, or the median interval of the first frames'
timestamps, so the video plays at the recording's own speed.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
from pydantic import Field

from fuzzyh_batch.errors import StageError
from fuzzyh_batch.params import StageParams
from fuzzyh_batch.stages import OutputFiles
from fuzzyh_batch.types import FrameResult, RecordingInfo
from fuzzyh_batch.writers import annotate

STAGE = "writer 'video'"
FPS_PROBE_FRAMES = 10  # frames buffered to measure the frame rate from timestamps
DEFAULT_FPS = 30.0  # when the rate cannot be measured (a single frame, equal timestamps)


class VideoParams(StageParams):
    codec: str = Field(
        "mp4v",
        min_length=4,
        max_length=4,
        description="FourCC of the video codec; mp4v works with every OpenCV build, avc1 (H.264) only where "
        "OpenCV's FFmpeg has an H.264 encoder",
    )
    fps: float | None = Field(
        None, gt=0, description="frames per second of the video (null = from the frame timestamps)"
    )
    estimators_in_labels: list[str] | None = Field(
        None, description="estimators whose distances the labels show, in this order (null = all)"
    )
    font_scale: float = Field(0.4, gt=0, description="size of the label text (OpenCV font scale; 0.4 is about 10 px)")
    scale: float = Field(
        1.0, gt=0, le=8, description="enlarge the frames by this factor before drawing (e.g. 2 for 320x240 footage)"
    )


def codec_available(codec: str, directory: Path) -> bool:
    """Whether OpenCV can open an MP4 writer with this FourCC (tried on a tiny file)."""
    probe = directory / f".codec-probe-{os.getpid()}-{codec}.mp4"
    writer = cv2.VideoWriter(str(probe), cv2.VideoWriter_fourcc(*codec), DEFAULT_FPS, (16, 16))
    try:
        return writer.isOpened()
    finally:
        writer.release()
        probe.unlink(missing_ok=True)


def fps_from_timestamps(timestamps_ns: list[int]) -> float:
    """Frames per second from the median interval between timestamps (robust to dropped frames)."""
    if len(timestamps_ns) >= 2:
        dt = np.diff(np.asarray(timestamps_ns, dtype=np.int64))
        dt = dt[dt > 0]
        if len(dt):
            return 1e9 / float(np.median(dt))
    return DEFAULT_FPS


class VideoWriter:
    """Writes one ``<recording id>.mp4`` per recording (see the module docstring)."""

    def __init__(self, params: VideoParams):
        self.params = params
        self._writer: cv2.VideoWriter | None = None
        self._pending: list[tuple[int, np.ndarray]] = []
        self._size: tuple[int, int] | None = None
        self._target: Path | None = None
        self._file: Path | None = None
        self.frames_written = 0
        self.fps: float | None = None
        self._tracked = False

    def open(self, recording: RecordingInfo, outputs: OutputFiles) -> None:
        p = self.params
        known = recording.estimator_names
        annotate.check_label_estimators(STAGE, p.estimators_in_labels, known)
        self._tracked = recording.tracker is not None
        self._target = outputs.path(f"{recording.id}.mp4")
        # OpenCV picks the container from the file name: write to a .mp4 name, rename at close
        self._file = self._target if self._target.suffix.lower() == ".mp4" else self._target.with_name(
            self._target.name + ".mp4"
        )
        if not codec_available(p.codec, self._file.parent):
            raise StageError(
                f"{STAGE}: codec {p.codec!r} (key 'codec') is not available in this OpenCV build for MP4 files "
                f"({self._target.name}); use 'mp4v'"
            )

    def write(self, result: FrameResult) -> None:
        frame = result.frame
        overlay = annotate.overlay_for(result, self.params.estimators_in_labels, self._tracked)
        canvas = annotate.draw(frame.image, overlay, self.params.font_scale, self.params.scale)
        size = (canvas.shape[1], canvas.shape[0])
        if self._size is None:
            self._size = size
        elif size != self._size:
            raise StageError(
                f"{STAGE}: frame {frame.index} of {frame.recording!r} is {size[0]}x{size[1]}, the video is "
                f"{self._size[0]}x{self._size[1]}; an MP4 keeps one frame size"
            )
        if self._writer is None:
            self._pending.append((frame.timestamp_ns, canvas))
            if self.params.fps is None and len(self._pending) < FPS_PROBE_FRAMES:
                return
            self._start()
        else:
            self._put(canvas)

    def close(self) -> None:
        if self._writer is None and self._pending:
            self._start()
        if self._writer is not None:
            self._writer.release()
            self._writer = None
            if self._file != self._target:
                os.replace(self._file, self._target)

    def abort(self) -> None:
        """The recording failed: end the video at the last frame written, so the runner's
        leftover ``.partial`` file plays up to the failure."""
        self._pending.clear()
        self.close()

    def _start(self) -> None:
        p = self.params
        self.fps = p.fps if p.fps is not None else fps_from_timestamps([t for t, _ in self._pending])
        writer = cv2.VideoWriter(str(self._file), cv2.VideoWriter_fourcc(*p.codec), self.fps, self._size)
        if not writer.isOpened():
            raise StageError(
                f"{STAGE}: OpenCV cannot write {self._file.name} with codec {p.codec!r} (key 'codec') at "
                f"{self._size[0]}x{self._size[1]}, {self.fps:.3g} fps"
            )
        self._writer = writer
        for _, canvas in self._pending:
            self._put(canvas)
        self._pending.clear()

    def _put(self, canvas: np.ndarray) -> None:
        self._writer.write(canvas)
        self.frames_written += 1
