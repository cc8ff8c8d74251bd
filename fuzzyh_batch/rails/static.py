"""`static`: the rails where the calibration marks put them, in every frame.

For a camera that does not move relative to the track (the paper's test site), the marks
are the rails. The polylines run through the marks, from the farthest mark down, and on
along the line of the two nearest marks to the bottom of the frame (``extend_to_bottom``).
"""

from __future__ import annotations

from pydantic import Field

from fuzzyh_batch.motion.pitch import PITCH_FROM_MARKS
from fuzzyh_batch.params import InputPath
from fuzzyh_batch.rails.common import RailFinderParams
from fuzzyh_batch.rails.marks_rails import check_image_size, load_rail_marks, rails_from_marks
from fuzzyh_batch.types import Frame, Rails


class StaticParams(RailFinderParams):
    calibration: InputPath = Field(
        description="rail marks file or calibration file (both have image_size, gauge_m, marks)"
    )
    extend_to_bottom: bool = Field(
        True, description="continue the rails from the nearest mark down to the bottom image row along a straight line"
    )


class StaticFinder:
    def __init__(self, params: StaticParams):
        self.params = params
        self.marks = load_rail_marks(params.calibration)
        self._rails: Rails | None = None

    def find(self, frame: Frame) -> Rails:
        if self._rails is None:
            check_image_size(self.marks, frame.width, frame.height, self.params.calibration, "static")
            self._rails = rails_from_marks(
                self.marks, frame.height, self.params.extend_to_bottom, clearance_m=self.params.clearance_m
            )
        # A copy per frame: results of different frames never share arrays. Rails from marks
        # were not measured in this frame: they say nothing of how the camera moved.
        r = self._rails
        return Rails(r.left.copy(), r.right.copy(), gauge_m=r.gauge_m, clearance_m=r.clearance_m, pitch_reason=PITCH_FROM_MARKS)
