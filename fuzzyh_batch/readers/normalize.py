"""Thermal normalisation: any frame (8-bit, 16-bit radiometric counts, float) to 8-bit.

A shared step every reader offers through a ``normalize`` parameter::

    normalize: {agc: percentile, low: 1, high: 99, polarity: white-hot}

The mapping is linear between two levels ``lo`` and ``hi`` (in the frame's own units, e.g.
raw counts), clipped::

    out = round(255 * clip((x - lo) / (hi - lo), 0, 1))        (white-hot)
    out = 255 - that                                          (black-hot)

``agc`` chooses the levels per frame: ``none`` the full range of the type (0..255 for 8-bit,
0..65535 for 16-bit: a plain shift to 8 bits), ``minmax`` the frame's minimum and maximum,
``percentile`` the ``low``-th and ``high``-th percentiles of the frame (in percent), ``fixed``
the raw counts ``low`` and ``high``. 16-bit frames take the fast route: levels from a
65536-bin histogram, the mapping with OpenCV's saturating arithmetic (no float copy).
"""

from __future__ import annotations

import math
from typing import Literal

import cv2
import numpy as np
from pydantic import Field, model_validator

from fuzzyh_batch.params import StageParams
from fuzzyh_batch.types import Frame

_PERCENTILE_DEFAULTS = (1.0, 99.0)


class NormalizeParams(StageParams):
    """How a reader turns frames into the 8-bit images detectors see."""

    agc: Literal["none", "minmax", "percentile", "fixed"] = Field(
        "percentile",
        description="automatic gain control: none (full range of the type), minmax (frame min..max), "
        "percentile (low..high percentiles of the frame), fixed (low..high raw counts)",
    )
    low: float | None = Field(
        None,
        description="percentile: lower percentile in percent (default 1); fixed: raw count mapped to 0 "
        "(required); unused otherwise",
    )
    high: float | None = Field(
        None,
        description="percentile: upper percentile in percent (default 99); fixed: raw count mapped to 255 "
        "(required); unused otherwise",
    )
    polarity: Literal["white-hot", "black-hot"] = Field(
        "white-hot", description="white-hot: warm is bright; black-hot: warm is dark (output inverted)"
    )

    @model_validator(mode="after")
    def _check_levels(self):
        if self.agc in ("none", "minmax"):
            if self.low is not None or self.high is not None:
                raise ValueError(f"low/high are not used with agc {self.agc!r}: remove them")
            return self
        if self.agc == "fixed" and (self.low is None or self.high is None):
            raise ValueError("agc 'fixed' needs both low and high (raw counts)")
        low, high = self.levels
        if not low < high:
            raise ValueError(f"low ({low}) must be below high ({high})")
        if self.agc == "percentile" and not (0.0 <= low and high <= 100.0):
            raise ValueError(f"percentiles low/high must lie in 0..100, got {low}..{high}")
        return self

    @property
    def levels(self) -> tuple[float, float]:
        """(low, high) with the percentile defaults filled in."""
        if self.agc == "percentile":
            return (
                _PERCENTILE_DEFAULTS[0] if self.low is None else self.low,
                _PERCENTILE_DEFAULTS[1] if self.high is None else self.high,
            )
        return (self.low, self.high)  # type: ignore[return-value]


def normalize_field():
    """The ``normalize`` field every reader's parameters carry (null: frames as recorded)."""
    return Field(
        None,
        description="thermal normalisation to 8-bit (agc, low, high, polarity); null: frames as recorded "
        "(when set, the recorded frame is kept as the frame's raw image)",
    )


class Normalizer:
    """Applies one :class:`NormalizeParams` to frames; build once per recording."""

    def __init__(self, params: NormalizeParams | None = None):
        self.params = params or NormalizeParams()

    def levels(self, image: np.ndarray) -> tuple[float, float]:
        """The (lo, hi) this frame maps to 0 and 255, in the frame's units."""
        p = self.params
        if p.agc == "none":
            if image.dtype == np.uint8:
                return 0.0, 255.0
            if image.dtype == np.uint16:
                return 0.0, 65535.0
            return 0.0, 255.0
        if p.agc == "fixed":
            return p.levels
        if p.agc == "minmax":
            if image.ndim == 2 and image.dtype in (np.uint8, np.uint16):
                lo, hi, _, _ = cv2.minMaxLoc(image)
                return float(lo), float(hi)
            return float(np.nanmin(image)), float(np.nanmax(image))
        low, high = p.levels
        if image.dtype in (np.uint8, np.uint16):
            return _histogram_percentiles(image, low, high)
        lo, hi = np.nanpercentile(image, [low, high])
        return float(lo), float(hi)

    def apply(self, image: np.ndarray) -> np.ndarray:
        """The 8-bit image (same shape) of a frame image of any numeric type."""
        lo, hi = self.levels(image)
        out = _linear_to_uint8(image, lo, hi)
        if self.params.polarity == "black-hot":
            out = cv2.bitwise_not(out)
        return out

    def frame(self, frame: Frame) -> Frame:
        """A copy of the frame with ``image`` normalised and the original kept in ``raw``."""
        return Frame(
            recording=frame.recording,
            index=frame.index,
            timestamp_ns=frame.timestamp_ns,
            image=self.apply(frame.image),
            raw=frame.image if frame.raw is None else frame.raw,
            source_name=frame.source_name,
        )


def apply(image: np.ndarray, params: NormalizeParams | None = None) -> np.ndarray:
    """Normalise one image to uint8 (default: percentile 1..99, white-hot)."""
    return Normalizer(params).apply(image)


def normalize_frame(frame: Frame, params: NormalizeParams | None = None) -> Frame:
    """The frame with its image normalised to uint8 and the original image kept in ``raw``."""
    return Normalizer(params).frame(frame)


def _histogram_percentiles(image: np.ndarray, low: float, high: float) -> tuple[float, float]:
    """Percentiles of an integer image from its histogram: exact for integer data (the
    "lower" interpolation of np.percentile) and several times faster than sorting."""
    bins = 256 if image.dtype == np.uint8 else 65536
    cumulative = np.cumsum(np.bincount(image.ravel(), minlength=bins))
    n = int(cumulative[-1])
    # rank k (0-based) of the sorted values: the first bin whose cumulative count exceeds k
    ranks = [math.floor((n - 1) * q / 100.0) for q in (low, high)]
    lo, hi = np.searchsorted(cumulative, np.array(ranks) + 1, side="left")
    return float(lo), float(hi)


def _linear_to_uint8(image: np.ndarray, lo: float, hi: float) -> np.ndarray:
    span = hi - lo
    if span <= 0:  # a flat frame: everything at or above the level is "hot"
        return np.where(image > lo, 255, 0).astype(np.uint8)
    scale = 255.0 / span
    if image.dtype == np.uint8:
        table = np.clip(np.rint((np.arange(256) - lo) * scale), 0, 255).astype(np.uint8)
        return cv2.LUT(image, table)
    if image.dtype == np.uint16 and lo == int(lo):
        # saturating subtract (negative -> 0), then scale with saturation at 255
        shifted = image if lo <= 0 else cv2.subtract(image, _scalar(int(lo), image))
        offset = -lo * scale if lo < 0 else 0.0
        return cv2.convertScaleAbs(shifted, alpha=scale, beta=offset)
    work = np.asarray(image, dtype=np.float32)
    out = np.clip(np.rint((work - np.float32(lo)) * np.float32(scale)), 0, 255)
    return np.nan_to_num(out, nan=0.0).astype(np.uint8)


def _scalar(value: int, image: np.ndarray):
    """An OpenCV scalar subtracting ``value`` from every channel."""
    channels = 1 if image.ndim == 2 else image.shape[2]
    return (value,) * channels + (0,) * (4 - channels) if channels > 1 else value
