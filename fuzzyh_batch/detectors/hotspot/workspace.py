"""Image-sized scratch arrays, reused from frame to frame.

A frame's search makes a dozen arrays of the image's size (the padded images and buffers of
the openings, the top-hat, the contrast, the masks, the labels). Each is 0.3-1.2 MB: more than
the C library keeps for reuse once its heap is trimmed, so a new one is often fresh memory
from the system whose pages fault in on first use: up to 2 ms a 640x480 frame, as much as some
of the image operations themselves. Reusing the arrays of the previous frame, written through
OpenCV's ``dst=``, avoids it. Work that depends only on the image's size and type (a line
opening's buffers and the views its passes read and write) is kept too: ``cached``.
"""

from __future__ import annotations

import threading

import numpy as np

MAX_ARRAYS = 64  # kept at most (the least recently used go): a few names for each image size in use
MAX_CACHED = 16  # objects of ``cached`` kept at most, likewise


class Workspace:
    """Named scratch arrays by shape and type; each thread has its own (a detector may serve
    several recordings' threads). An array is valid until the same name, shape and type is
    asked for again."""

    def __init__(self) -> None:
        self._local = threading.local()

    def array(self, name: str, shape: tuple[int, ...], dtype) -> np.ndarray:
        return self._get(name, shape, dtype)[0]

    def cached(self, key: tuple, build):
        """The object ``build()`` made the first time this thread asked for ``key`` (e.g. one
        holding its own scratch arrays for an image size), kept while it is in use."""
        objects: dict = self._local.__dict__.setdefault("cached", {})
        found = objects.pop(key, None)
        if found is None:
            found = build()
        objects[key] = found  # the most recently used last
        while len(objects) > MAX_CACHED:
            objects.pop(next(iter(objects)))
        return found

    def zeros(self, name: str, shape: tuple[int, ...], dtype, window: tuple[slice, ...]) -> np.ndarray:
        """An array of zeros outside ``window``, which the caller is about to write whole:
        when reused, only the window written the time before is cleared."""
        found, written = self._get(name, shape, dtype)
        if written is None:
            found.fill(0)
        else:
            found[written] = 0
        self._local.written[(name, found.shape, found.dtype.str)] = window
        return found

    def _get(self, name: str, shape: tuple[int, ...], dtype) -> tuple[np.ndarray, tuple[slice, ...] | None]:
        """The array and the window ``zeros`` last handed out in it (None: a new array)."""
        state = self._local.__dict__
        arrays: dict = state.setdefault("arrays", {})
        written: dict = state.setdefault("written", {})
        key = (name, tuple(int(n) for n in shape), np.dtype(dtype).str)
        found = arrays.pop(key, None)
        if found is None:
            found = np.empty(key[1], dtype=dtype)
            written.pop(key, None)
        arrays[key] = found  # the most recently used last
        while len(arrays) > MAX_ARRAYS:
            written.pop(next(iter(arrays)), None)
            arrays.pop(next(iter(arrays)))
        return found, written.get(key)
