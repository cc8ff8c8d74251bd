"""What every rail finder shares: the on-track clearance and reach, polarity, the ridge
threshold."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from fuzzyh_batch.params import InputPath, StageParams
from fuzzyh_batch.types import Rails

# How the rails look against the ballast, whatever the palette: at night rails are usually
# colder than the ballast, which is dark on a white-hot palette and bright on a black-hot one.
Polarity = Literal["auto", "bright", "dark"]


class RailFinderParams(StageParams):
    clearance_m: float = Field(
        0.8,
        ge=0,
        description="how far beyond each rail (metres, converted to pixels through the gauge at the foot "
        "point's row) a foot point still counts as on the track",
    )


class RidgeFinderParams(RailFinderParams):
    """Finders that look for the rails in the image."""

    calibration: InputPath | None = Field(
        None,
        description="rail marks file or calibration file (both have image_size, gauge_m, marks): where the rails "
        "are expected, and the gauge; optional",
    )
    gauge_m: float = Field(1.435, gt=0, description="track gauge in metres (the calibration's gauge_m wins when given)")
    polarity: Polarity = Field(
        "auto",
        description="how the rails look in the image: 'bright' (brighter than the ballast around them), 'dark' "
        "(darker), or 'auto' (whichever gives the better pair of rails)",
    )
    threshold_sigma: float = Field(
        3.0, gt=0, description="ridge response a row needs to count as rail, in noise standard deviations"
    )
    rail_width_m: float = Field(0.072, gt=0, description="width of the rail head seen from above, metres")
    min_gauge_px: float = Field(
        3.0, gt=0, description="the rails are followed up to the row where they are this close together, pixels"
    )
    min_rows: int = Field(20, ge=2, description="a rail found on fewer image rows than this is not reported, rows")


def sign_options(polarity: Polarity) -> tuple[float, ...]:
    """Ridge signs to try: +1 finds bright rails, -1 dark ones."""
    return {"bright": (1.0,), "dark": (-1.0,), "auto": (1.0, -1.0)}[polarity]


def on_track_reach(rails: Rails, margin_rows: float = 0.0) -> float:
    """Rows above the rails' top over which the on-track test continues them (see
    ``Rails.reach_rows``): the rows not reported as unsure, and two gauges more. Far rails are
    straight over that stretch, and the far end of the found rails is often just where people
    on the track hide them."""
    gauge = float(rails.gauge_px(rails.top_row))
    return float(margin_rows + 2.0 * gauge) if np.isfinite(gauge) else float(margin_rows)
