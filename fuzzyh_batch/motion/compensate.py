"""Correcting foot points for the camera's pitch: what every calibration-based estimator shares.

A pitch of the camera by a small angle shifts the whole image by about ``f x angle`` rows, so
a foot point seen at row ``v`` is where the calibration expects row ``v - pitch_offset_px``.
Each estimator that stands on the calibrated track plane takes the ``compensate`` parameter
(declared once, here) and corrects its foot points with :func:`compensated_feet`, its boxes
with :func:`compensated_boxes`, or a row with :func:`frame_offset`. The correction comes before
a calibration's undistortion (``Calibration.to_ideal``): the offset is measured in the image.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from fuzzyh_batch.params import StageParams
from fuzzyh_batch.types import Detections, Rails, compensated_foot_points

Compensation = Literal["rails", "none"]


class Compensated(StageParams):
    """Parameters of an estimator that can correct its foot points for the camera's pitch."""

    compensate: Compensation = Field(
        "rails",
        description="rails: correct each foot row by the frame's pitch offset measured on the rails (when the "
        "frame's rails carry one; see the pipeline's motion section); none: use the foot point as detected",
    )


def frame_offset(rails: Rails | None, compensate: Compensation) -> float:
    """The pitch offset to take off this frame's foot rows, pixels (0 when there is none or
    compensation is off)."""
    if compensate == "none" or rails is None or rails.pitch_offset_px is None:
        return 0.0
    return float(rails.pitch_offset_px)


def compensated_feet(detections: Detections, rails: Rails | None, compensate: Compensation) -> np.ndarray:
    """(N, 2) foot points where the calibration expects them: ``(u, v - pitch_offset_px)`` with
    ``compensate: rails`` (``fuzzyh_batch.types.compensated_foot_points``, which the trackers
    use too), the foot points as detected with ``none``."""
    return compensated_foot_points(detections, rails) if compensate == "rails" else detections.foot_points


def compensated_boxes(xyxy: np.ndarray, offset: float) -> np.ndarray:
    """Boxes (N, 4) moved up by ``offset`` rows, as the calibration expects them (a copy when
    moved)."""
    if not offset:
        return xyxy
    out = xyxy.copy()
    out[:, [1, 3]] -= offset
    return out
