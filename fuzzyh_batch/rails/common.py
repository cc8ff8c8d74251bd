"""What every rail finder shares: the on-track clearance, polarity, the ridge threshold, the
extrapolation of the track beyond the found rails."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from fuzzyh_batch.params import InputPath, StageParams
from fuzzyh_batch.rails.fit import interp, nan_to_zero
from fuzzyh_batch.rails.model import FAR_PART, GroundMap, extrapolate, fit_far_models, points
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
    extrapolate: bool = Field(
        True,
        description="continue the track beyond the farthest found rows from a model fitted to the found rails "
        "(reported as extrapolated rows; the on-track test uses them, measurements do not)",
    )
    extrapolate_to_gauge_px: float = Field(
        3.0,
        gt=0,
        description="the extrapolated track goes on up to where its rails are this close together, pixels "
        "(3 px: 2 km at f 4200 px)",
    )


def sign_options(polarity: Polarity) -> tuple[float, ...]:
    """Ridge signs to try: +1 finds bright rails, -1 dark ones."""
    return {"bright": (1.0,), "dark": (-1.0,), "auto": (1.0, -1.0)}[polarity]


def rails_with_extrapolation(
    v: np.ndarray,
    ul: np.ndarray,
    ur: np.ndarray,
    params: "RidgeFinderParams",
    gauge_m: float,
    ground: GroundMap | None = None,
    gauge_top: float | None = None,
) -> Rails:
    """The Rails of found rails, both known on rows v (ascending), continued beyond their top
    from the track model fitted to their far part (when ``params.extrapolate``), with
    ``found_top_row`` where the found rails end (and ``gauge_top_row``, ``gauge_top``, where
    both were measured)."""
    left, right = points(ul, v), points(ur, v)
    found_top = float(v[0])
    if params.extrapolate:
        top_u = (float(ul[0]), float(ur[0]))
        model, near = fit_far_models(v, ul, ur, gauge_m, ground, (FAR_PART, NEAR_PART))
        beyond = None
        if model is not None:
            beyond = extrapolate(model, found_top, top_u, params.extrapolate_to_gauge_px)
        if beyond is not None:
            # Fitted over a long stretch, the model holds where the track keeps its shape (a
            # uniform curve or climb); where the shape changes within the stretch (a curve
            # starting: on `curved` the long fit was 20 px off 40 m beyond the found rails),
            # the model fitted nearer the top alone bends elsewhere: believed only as far as
            # both agree.
            mine = extrapolate(near, found_top, top_u, params.extrapolate_to_gauge_px) if near is not None else None
            beyond = _while_agreeing(beyond, mine)
        if beyond is not None:
            left, right = np.vstack([beyond[0][:-1], left]), np.vstack([beyond[1][:-1], right])
    return Rails(left, right, gauge_m=gauge_m, clearance_m=params.clearance_m, found_top_row=found_top, gauge_top_row=gauge_top)


# The model fitted near the top of the found rails only: where the gauge is at most this times
# its top value (the long fit's is FAR_PART).
NEAR_PART = 3.0
AGREE_GAUGES = 0.75  # two extrapolations agree within this share of the gauge at the row ...
AGREE_PX = 1.0  # ... or this many pixels, whichever is more


def _while_agreeing(
    beyond: tuple[np.ndarray, np.ndarray], other: tuple[np.ndarray, np.ndarray] | None
) -> tuple[np.ndarray, np.ndarray] | None:
    """The extrapolated polylines ``beyond`` (ascending rows, the found top last) cut to the
    rows, from the found top up, where ``other`` (another model's) has both rails within
    AGREE_GAUGES gauges (or AGREE_PX) of them. None when fewer than two rows are left."""
    if other is None:
        return None
    v = beyond[0][:, 1]
    ol = interp(v, other[0][:, 1], other[0][:, 0], left=np.nan)
    orr = interp(v, other[1][:, 1], other[1][:, 0], left=np.nan)
    gauge = beyond[1][:, 0] - beyond[0][:, 0]
    tol = np.maximum(AGREE_GAUGES * gauge, AGREE_PX)
    with np.errstate(invalid="ignore"):
        ok = (np.abs(ol - beyond[0][:, 0]) <= tol) & (np.abs(orr - beyond[1][:, 0]) <= tol)
    bad = (~ok[::-1]).nonzero()[0]  # from the found top up
    n = int(bad[0]) if bad.size else len(v)
    if n < 2:
        return None
    return beyond[0][len(v) - n :], beyond[1][len(v) - n :]


def ground_reach(gauge_px: np.ndarray) -> np.ndarray:
    """How far either side of a rail its ground (the ballast) is sampled, pixels: three
    quarters of a gauge, about as far as the ballast bed reaches beyond the rail."""
    return 0.75 * nan_to_zero(gauge_px)
