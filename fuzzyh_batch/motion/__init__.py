"""Camera motion: each frame's pitch against the calibration, from the rails near the camera,
and the correction of foot points by it.

>>> from fuzzyh_batch.motion import GaugeLaw, MotionParams, RailPitch
>>> pitch = RailPitch(GaugeLaw.from_marks(marks, 15.0), MotionParams())   # one per recording
>>> pitch.measure(rails)          # sets rails.pitch_offset_px (pixels) and rails.pitch_reason
"""

from fuzzyh_batch.motion.compensate import Compensated, compensated_boxes, compensated_feet, frame_offset
from fuzzyh_batch.motion.pitch import (
    PITCH_FEW_ROWS,
    PITCH_FROM_MARKS,
    PITCH_HELD,
    PITCH_NO_RAILS,
    PITCH_POOR_FIT,
    PITCH_REASONS,
    GaugeLaw,
    MotionParams,
    PitchEstimate,
    PitchFit,
    RailPitch,
    fit_gauge_law,
    near_gauges,
    rail_centres,
)

__all__ = [
    "PITCH_FEW_ROWS",
    "PITCH_FROM_MARKS",
    "PITCH_HELD",
    "PITCH_NO_RAILS",
    "PITCH_POOR_FIT",
    "PITCH_REASONS",
    "Compensated",
    "GaugeLaw",
    "MotionParams",
    "PitchEstimate",
    "PitchFit",
    "RailPitch",
    "compensated_boxes",
    "compensated_feet",
    "fit_gauge_law",
    "frame_offset",
    "near_gauges",
    "rail_centres",
]
