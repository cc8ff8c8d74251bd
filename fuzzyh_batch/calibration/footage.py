"""Rail marks from footage: people standing on the track at known distances, as the paper did.

In each listed frame the rail finder gives the rails and the detector gives the people; a
person's foot row ``v`` at a known distance is where the track is at that distance, so the two
rails at row ``v`` give the rail mark ``{distance_m, left: (u_left(v), v), right: (u_right(v), v)}``.

The stand points file lists the frames, as YAML::

    points:                       # or just the list
      - {frame: 120, distance_m: 400}
      - {frame: 480, distance_m: 600}
      - {frame: 480, distance_m: 650}  # two people in one frame: nearer distance = lower foot

or as CSV with the header ``frame,distance_m``. Several frames at one distance are averaged.
"""

from __future__ import annotations

import csv
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from fuzzyh_batch import yamlfile
from fuzzyh_batch.calibration.marks import RailMarks
from fuzzyh_batch.errors import CalibrationError
from fuzzyh_batch.stages import Detector, RailFinder
from fuzzyh_batch.types import Frame, Rails


class StandPoint(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    frame: int = Field(ge=0, description="frame index in the recording (0-based, as the reader numbers frames)")
    distance_m: float = Field(gt=0, description="distance along the track of the person standing there, metres")


@dataclass(frozen=True)
class FootMark:
    """One person used as a mark: where the foot was and where the rails were at that row."""

    frame: int
    distance_m: float
    foot: tuple[float, float]
    left: tuple[float, float]
    right: tuple[float, float]
    score: float
    gauge_m: float  # the gauge the rail finder's rails carry


def load_stand_points(path: str | Path) -> list[StandPoint]:
    """Read the (frame, distance) list from YAML or CSV; problems are one-line CalibrationErrors."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise CalibrationError(f"{path}: cannot read stand points: {exc.strerror or exc}") from None
    if path.suffix.lower() == ".csv":
        rows = list(csv.DictReader(text.splitlines()))
        where = lambda i: f"row {i + 2}"  # noqa: E731 - header is row 1
    else:
        try:
            data = yamlfile.safe_load(text)
        except yaml.YAMLError as exc:
            raise CalibrationError(f"{path}: not valid YAML: {str(exc).splitlines()[0]}") from None
        rows = data.get("points") if isinstance(data, dict) else data
        where = lambda i: f"points[{i}]"  # noqa: E731
    if not isinstance(rows, list) or not rows:
        raise CalibrationError(f"{path}: expected a list of points, each {{frame, distance_m}}")
    points = []
    for i, row in enumerate(rows):
        try:
            points.append(StandPoint.model_validate(row))
        except ValidationError as exc:
            err = exc.errors()[0]
            key = ".".join(str(p) for p in err["loc"])
            raise CalibrationError(f"{path}: {where(i)}: {key}: {err['msg']}") from None
    return points


def extend_rails(rails: Rails, fraction: float = 1 / 3) -> Rails:
    """The rails continued beyond their farthest row as straight lines, up to (just short of)
    the point where those lines meet. Each rail's line is fitted to the farthest ``fraction``
    of the rows where it was found. Only right where the track is straight beyond them."""

    def far_line(poly: np.ndarray) -> tuple[float, float]:
        v = poly[:, 1]
        part = poly[v <= v[0] + fraction * (v[-1] - v[0])]
        part = part if len(part) >= 2 else poly[:2]
        a, b = np.polyfit(part[:, 1], part[:, 0], 1)
        return float(a), float(b)

    (al, bl), (ar, br) = far_line(rails.left), far_line(rails.right)
    top = rails.top_row
    if al == ar:
        return rails
    v_meet = (br - bl) / (al - ar)
    if not v_meet < top:
        return rails
    start = v_meet + 1e-3 * (top - v_meet)
    left = np.vstack([[al * start + bl, start], rails.left])
    right = np.vstack([[ar * start + br, start], rails.right])
    return Rails(left, right, gauge_m=rails.gauge_m, clearance_m=rails.clearance_m)


def find_foot_marks(
    frame: Frame,
    distances: list[float],
    detector: Detector,
    rail_finder: RailFinder,
    label: str | None = "person",
    clearance_m: float = 0.0,
    extend: bool = False,
) -> list[FootMark]:
    """The marks of one frame: the ``len(distances)`` best-scoring detections (of ``label``,
    None = any) whose foot lies between the rails (widened by ``clearance_m`` each side),
    nearest distance to the lowest foot. ``extend``: continue the rails straight beyond the
    farthest row the rail finder reached (:func:`extend_rails`)."""
    rails = rail_finder.find(frame)
    if rails is None:
        raise CalibrationError(f"frame {frame.index}: the rail finder found no rails")
    dets = detector.detect(frame, rails)
    rails = rails.found()  # marks are measured on the rails, not on the finder's extrapolation
    if extend:
        rails = extend_rails(rails)
    feet = dets.foot_points
    keep = rails.contains(feet[:, 0], feet[:, 1], clearance_m) if len(dets) else np.zeros(0, dtype=bool)
    if label is not None and len(dets):
        keep &= dets.label.astype(str) == label
    idx = np.flatnonzero(keep)
    what = f"{label} detection(s)" if label else "detection(s)"
    if len(idx) < len(distances):
        raise CalibrationError(
            f"frame {frame.index}: {len(idx)} {what} on the track, need {len(distances)} "
            f"(for {', '.join(f'{d:g}' for d in distances)} m)"
        )
    best = idx[np.argsort(-dets.score[idx], kind="stable")[: len(distances)]]
    best = best[np.argsort(-feet[best, 1], kind="stable")]  # lowest foot (nearest) first
    out = []
    for i, d in zip(best, sorted(distances)):
        u, v = feet[i]
        ul, ur = (float(x) for x in rails.u_at(v))
        if not (np.isfinite(ul) and np.isfinite(ur)):
            raise CalibrationError(f"frame {frame.index}: the rails are not known at the foot row {v:.1f} of the person at {d:g} m")
        out.append(FootMark(frame.index, float(d), (float(u), float(v)), (ul, float(v)), (ur, float(v)), float(dets.score[i]), rails.gauge_m))
    return out


def marks_from_frames(
    frames: Iterable[Frame],
    points: list[StandPoint],
    detector: Detector,
    rail_finder: RailFinder,
    *,
    label: str | None = "person",
    gauge_m: float | None = None,
    clearance_m: float = 0.0,
    extend_rails: bool = False,
) -> tuple[RailMarks, list[FootMark]]:
    """Go through ``frames`` (stopping after the last listed one) and turn the listed frames
    into rail marks (see :func:`find_foot_marks`). Marks at one distance from several frames
    are averaged. The gauge is ``gauge_m`` if given, else the one the rails carry."""
    wanted: dict[int, list[float]] = defaultdict(list)
    for p in points:
        wanted[p.frame].append(p.distance_m)
    last = max(wanted)
    found: list[FootMark] = []
    size = None
    for frame in frames:
        if frame.index in wanted:
            size = (frame.width, frame.height)
            found.extend(
                find_foot_marks(frame, wanted.pop(frame.index), detector, rail_finder, label, clearance_m, extend_rails)
            )
        if frame.index >= last:
            break
    if wanted:
        raise CalibrationError(f"frame(s) not in the recording: {', '.join(str(i) for i in sorted(wanted))}")
    by_distance: dict[float, list[FootMark]] = defaultdict(list)
    for m in found:
        by_distance[m.distance_m].append(m)
    marks = [
        {
            "distance_m": d,
            "left": tuple(np.mean([m.left for m in group], axis=0)),
            "right": tuple(np.mean([m.right for m in group], axis=0)),
        }
        for d, group in sorted(by_distance.items())
    ]
    gauge = gauge_m or found[0].gauge_m
    return RailMarks(image_size=size, gauge_m=gauge, marks=marks), found
