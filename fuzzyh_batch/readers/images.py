"""The ``images`` reader: a folder (or glob) of frame files as one recording.

PNG, TIFF, JPEG, BMP, PNM frames, 8- or 16-bit, mono or colour (colour frames become BGR, an
alpha channel is dropped), read one at a time with OpenCV in natural sort order (frame2
before frame10). Frame times come from ``fps`` (frame i at i / fps seconds) or, without it,
from the file names: ``name_pattern`` is searched in each file name, its ``t`` group (or the
whole match) is a number in ``name_unit``. The default pattern takes the last number in the
name, e.g. ``cam0_1700000000123456789.png`` -> 1700000000123456789 ns.
"""

from __future__ import annotations

import glob
import re
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Iterator, Literal

import cv2
import numpy as np
from pydantic import Field, field_validator

from fuzzyh_batch.errors import RecordingError
from fuzzyh_batch.readers.common import FrameRangeParams, FrameSourceBase, is_glob, natural_key, recording_id
from fuzzyh_batch.readers.ros_images import SKIP_UNDECODABLE
from fuzzyh_batch.types import Frame

IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp", ".pgm", ".ppm", ".pnm")
_UNIT_NS = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "ns": 1}
SKIP_UNSUPPORTED_TYPE = "unsupported_pixel_type"


class ImagesParams(FrameRangeParams):
    fps: float | None = Field(
        None, gt=0, description="frame rate in frames per second: frame i is at i / fps s; null: times from file names"
    )
    name_pattern: str = Field(
        r"(?P<t>\d+(?:\.\d+)?)(?!.*\d)",
        description="regular expression searched in each file name when fps is null; its group 't' "
        "(or the whole match) is the frame time; default: the last number in the name",
    )
    name_unit: Literal["s", "ms", "us", "ns"] = Field("ns", description="unit of the time in file names")
    pattern: str | None = Field(
        None,
        description="glob of the frame files inside a folder, e.g. '*.png'; null: every "
        + ", ".join(IMAGE_SUFFIXES)
        + " file",
    )

    @field_validator("name_pattern")
    @classmethod
    def _compiles(cls, value: str) -> str:
        try:
            re.compile(value)
        except re.error as err:
            raise ValueError(f"not a regular expression: {err}") from None
        return value


class ImagesReader:
    """Reads a folder or glob of frame files as one recording."""

    # a glob input names ONE recording: the runner should hand it over unexpanded
    accepts_globs = True

    def __init__(self, params: ImagesParams | None = None):
        self.params = params or ImagesParams()

    def recordings(self, path: Path) -> list[Path]:
        """A folder holding frames is one recording; a folder of such folders gives each;
        a glob (``runs/a/*.png``) is one recording; a single image file is a recording of
        one frame."""
        path = Path(path)
        if is_glob(path) and not path.exists():
            if not glob.glob(str(path)):
                raise RecordingError(f"{path}: no file matches")
            return [path]
        if path.is_dir():
            if self._files_in(path):
                return [path]
            return sorted((d for d in path.iterdir() if d.is_dir() and self._files_in(d)), key=natural_key)
        if path.is_file():
            return [path]
        raise RecordingError(f"{path}: no such file or folder")

    def open(self, path: Path) -> "ImageSequence":
        path = Path(path)
        if is_glob(path) and not path.exists():
            files = [Path(p) for p in glob.glob(str(path)) if Path(p).is_file()]
            recording = recording_id(path)
        elif path.is_dir():
            files = self._files_in(path)
            recording = path.name
        elif path.is_file():
            files = [path]
            recording = path.stem
        else:
            raise RecordingError(f"{path}: no such file or folder")
        if not files:
            raise RecordingError(f"{path}: no frame files ({self._wanted()})")
        return ImageSequence(recording, sorted(files, key=natural_key), self.params)

    def _files_in(self, folder: Path) -> list[Path]:
        if self.params.pattern:
            return [p for p in folder.glob(self.params.pattern) if p.is_file()]
        return [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]

    def _wanted(self) -> str:
        return f"pattern {self.params.pattern!r}" if self.params.pattern else "expected " + ", ".join(IMAGE_SUFFIXES)


class ImageSequence(FrameSourceBase):
    """The frames of a sorted list of image files."""

    def __init__(self, recording: str, files: list[Path], params: ImagesParams):
        super().__init__(recording, params)
        self.files = files
        self.params: ImagesParams = params
        self.timestamps_ns = self._timestamps()

    @property
    def frame_count(self) -> int:
        return self.params.count(len(self.files))

    def _timestamps(self) -> list[int]:
        p = self.params
        if p.fps is not None:
            return [round(i * 1e9 / p.fps) for i in range(len(self.files))]
        regex = re.compile(p.name_pattern)
        unit = _UNIT_NS[p.name_unit]
        out = []
        for f in self.files:
            m = regex.search(f.name)
            if m is None:
                raise RecordingError(
                    f"{f}: name_pattern {p.name_pattern!r} finds no time in the file name; "
                    "set fps or a name_pattern that matches"
                )
            text = m.group("t") if "t" in regex.groupindex else m.group(0)
            try:
                # decimal arithmetic: a float would round a Unix time in seconds to 1/4 us
                out.append(int((Decimal(text) * unit).to_integral_value()))
            except (InvalidOperation, ValueError):
                raise RecordingError(f"{f}: {text!r} from the file name is not a number") from None
        return out

    def _frames(self) -> Iterator[Frame]:
        p = self.params
        for index, path in enumerate(self.files):
            if p.done(index):
                break
            if not p.selects(index):
                continue
            image = _read(path)
            if image is None:
                self.skip(SKIP_UNDECODABLE)
                continue
            if image.dtype not in (np.uint8, np.uint16) and p.normalize is None:
                self.skip(SKIP_UNSUPPORTED_TYPE)
                continue
            yield Frame(self.recording, index, self.timestamps_ns[index], image, source_name=path.name)


def _read(path: Path) -> np.ndarray | None:
    """The image of a file as stored (bit depth kept), mono or BGR; None if unreadable."""
    try:
        data = np.fromfile(path, dtype=np.uint8)  # also for non-ASCII paths
    except OSError:
        return None
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None:
        return None
    if image.ndim == 3:
        if image.shape[2] == 4:
            image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
        elif image.shape[2] == 1:
            image = image[:, :, 0]
    return image
