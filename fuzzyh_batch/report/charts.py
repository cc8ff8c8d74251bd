"""The interactive charts of the review page, as Vega-Lite specifications built with Altair.

Per recording: a timeline (one lane per track or detection cluster, a bar wherever it was
seen, coloured by whether it was on the track) and the distance over time, one panel per
estimator, one line per object (the true distance dashed when there is truth). Both zoom and
pan along time; clicking an object in the legend picks it out. The data is embedded in the
specification as CSV text (about a third of the size of JSON rows); the page renders the
specifications with vega-embed, which it carries inline.
"""

from __future__ import annotations

import csv
import io
import json
from functools import lru_cache
from typing import Sequence

import numpy as np

from fuzzyh_batch.report.data import Table
from fuzzyh_batch.report.matching import Matches
from fuzzyh_batch.report.objects import RecordingObjects, ReviewObject
from fuzzyh_batch.writers import annotate

STATE_ON, STATE_NEAR, STATE_UNKNOWN = "on the track", "beside the track", "no rails"
STATE_COLOURS = {
    STATE_ON: annotate.COLOUR_ON_TRACK,
    STATE_NEAR: annotate.COLOUR_OFF_TRACK,
    STATE_UNKNOWN: annotate.COLOUR_UNKNOWN,
}
MAX_POINTS_PER_LINE = 200  # points per object and estimator: enough for the eye, keeps the page small
MIN_POINTS_PER_LINE = 20
MAX_POINTS_PER_CHART = 8000
LANE_PX = 20
WIDTH = "container"
PANEL_WIDTH = 1060


def _hex(rgb) -> str:
    return "#" + "".join(f"{round(255 * c):02x}" for c in rgb)


def _csv(header: Sequence[str], rows: Sequence[Sequence]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def _inline(alt, header: Sequence[str], rows: Sequence[Sequence], numbers: Sequence[str]):
    return alt.InlineData(values=_csv(header, rows), format=alt.DataFormat(type="csv", parse={n: "number" for n in numbers}))


def _state(on_track: float) -> str:
    if not np.isfinite(on_track):
        return STATE_UNKNOWN
    return STATE_ON if on_track >= 0.5 else STATE_NEAR


def segments(frame: np.ndarray, time_s: np.ndarray, on_track: np.ndarray, max_gap_frames: int, frame_s: float) -> list[tuple[float, float, str, int]]:
    """Runs of one object's detections (sorted by time) with no gap over ``max_gap_frames`` and
    one on-track state: (start s, end s, state, detections); a run ends one frame after its
    last detection."""
    if not len(frame):
        return []
    states = [_state(v) for v in on_track.tolist()]
    breaks = np.nonzero((np.diff(frame) > max_gap_frames) | (np.array(states[1:]) != np.array(states[:-1])))[0] + 1
    out = []
    for a, b in zip(np.r_[0, breaks], np.r_[breaks, len(frame)]):
        out.append((float(time_s[a]), float(time_s[b - 1]) + frame_s, states[a], int(b - a)))
    return out


def frame_seconds(time_s: np.ndarray) -> float:
    d = np.diff(np.unique(time_s[np.isfinite(time_s)]))
    return float(np.median(d)) if len(d) else 0.04


def _with_data(template: str, header: Sequence[str], rows: Sequence[Sequence]) -> dict:
    """A specification of :func:`_timeline_template` or :func:`_distance_template` with its data
    (Altair moved the empty data of the template to a named dataset: it goes back inline)."""
    spec = json.loads(template)
    spec.pop("datasets", None)
    spec["data"] = {"values": _csv(header, rows), "format": spec["data"]["format"]}
    return spec


TIMELINE_FIELDS = ("object", "order", "anchor", "start", "end", "state", "detections")


@lru_cache(maxsize=None)
def _timeline_template() -> str:
    """The timeline's specification without its data (built and validated by Altair once a
    process: it costs a fraction of a second, a run may have many recordings)."""
    import altair as alt

    data = _inline(alt, TIMELINE_FIELDS, [], ["order", "start", "end", "detections"])
    zoom = alt.selection_interval(bind="scales", encodings=["x"])
    chart = (
        alt.Chart(data)
        .mark_bar(height=LANE_PX * 0.7)
        .encode(
            x=alt.X("start:Q", title="time since the recording's first detection (s)"),
            x2="end:Q",
            y=alt.Y("object:N", sort=alt.EncodingSortField("order"), title=None),
            color=alt.Color(
                "state:N",
                scale=alt.Scale(domain=list(STATE_COLOURS), range=[_hex(c) for c in STATE_COLOURS.values()]),
                legend=alt.Legend(title=None, orient="top"),
            ),
            tooltip=["object:N", "state:N", alt.Tooltip("start:Q", format=".2f"), alt.Tooltip("end:Q", format=".2f"), "detections:Q"],
            href=alt.Href("link:N"),
        )
        .transform_calculate(link="'#' + datum.anchor")
        .add_params(zoom)
        .properties(width=WIDTH)
    )
    return json.dumps(chart.to_dict())


def timeline(rec: RecordingObjects, dets: Table, max_gap_frames: int = 5) -> dict:
    """The timeline of one recording (Vega-Lite spec as a dict)."""
    frame_s = frame_seconds(dets.timestamp_s[dets.recording == rec.recording])
    rows = []
    for order, obj in enumerate(rec.objects):
        r = obj.rows
        on = dets.on_track[r] if dets.on_track is not None else np.full(len(r), np.nan)
        for start, end, state, n in segments(dets.frame[r], dets.timestamp_s[r], on, max_gap_frames, frame_s):
            rows.append([obj.name, order, obj.anchor, round(start - rec.t0, 3), round(end - rec.t0, 3), state, n])
    spec = _with_data(_timeline_template(), TIMELINE_FIELDS, rows)
    spec["height"] = max(LANE_PX * len(rec.objects), 40)
    return spec


def _thin(rows: np.ndarray, limit: int) -> np.ndarray:
    if len(rows) <= limit:
        return rows
    return rows[np.unique(np.linspace(0, len(rows) - 1, limit).round().astype(int))]


def points_per_line(objects: int, estimators: int) -> int:
    """Points drawn per object and estimator: at most MAX_POINTS_PER_LINE, fewer when a
    recording has many objects, so that a chart holds about MAX_POINTS_PER_CHART points."""
    return int(np.clip(MAX_POINTS_PER_CHART // max(objects * (estimators + 1), 1), MIN_POINTS_PER_LINE, MAX_POINTS_PER_LINE))


def distance_over_time(
    rec: RecordingObjects, dets: Table, truth: Table | None = None, matches: Matches | None = None
) -> dict | None:
    """Distance over time of one recording's objects, one panel per estimator (Vega-Lite spec
    as a dict), or None without estimators. Tracks show their smoothed distances when the
    run has them. The true distance (of the true object each detection matched) is stored
    once and drawn in every panel."""
    if not dets.estimators or not rec.objects:
        return None
    true_of = dict(zip(matches.detection.tolist(), matches.truth.tolist())) if truth is not None and matches is not None else {}
    limit = points_per_line(len(rec.objects), len(dets.estimators))
    rows = []
    for order, obj in enumerate(rec.objects):
        pick = _thin(obj.rows, limit)
        t = np.round(dets.timestamp_s[pick] - rec.t0, 2).tolist()
        source = dets.smoothed if obj.smoothed and dets.smoothed else dets.distances
        for name in dets.estimators:
            values = np.round(source.get(name, dets.distances[name])[pick], 1).tolist()
            rows += [[name, obj.name, order, ti, v] for ti, v in zip(t, values) if np.isfinite(v)]
        if true_of:
            true_d = [(ti, float(truth.distance_m[true_of[r]])) for ti, r in zip(t, pick.tolist()) if r in true_of]
            rows += [["", obj.name, order, ti, round(d, 1)] for ti, d in true_d if np.isfinite(d)]
    template = _distance_template(tuple(dets.estimators), any(o.smoothed for o in rec.objects), bool(true_of))
    return _with_data(template, DISTANCE_FIELDS, rows)


DISTANCE_FIELDS = ("estimator", "object", "order", "t", "distance")


@lru_cache(maxsize=None)
def _distance_template(estimators: tuple[str, ...], smoothed: bool, truth: bool) -> str:
    """The distance chart's specification without its data (see :func:`_timeline_template`)."""
    import altair as alt

    data = _inline(alt, DISTANCE_FIELDS, [], ["order", "t", "distance"])
    pick_object = alt.selection_point(fields=["object"], bind="legend")
    zoom = alt.selection_interval(bind="scales", encodings=["x"])  # one for all panels: they zoom together
    panels = []
    for k, name in enumerate(estimators):
        last = k == len(estimators) - 1
        panel = (
            alt.Chart()
            .mark_line(strokeWidth=1.5)
            .encode(
                x=alt.X("t:Q", title="time since the recording's first detection (s)" if last else None),
                y=alt.Y("distance:Q", title=f"{name} (m)", scale=alt.Scale(zero=False)),
                color=alt.Color("object:N", sort=alt.EncodingSortField("order"), legend=alt.Legend(title="object (click)")),
                strokeDash=alt.StrokeDash("series:N", scale=alt.Scale(domain=["estimate", "truth"], range=[[1, 0], [4, 3]]),
                                          legend=alt.Legend(title=None) if truth else None),  # fmt: skip
                opacity=alt.condition(pick_object, alt.value(1.0), alt.value(0.12)),
                tooltip=["object:N", "series:N", alt.Tooltip("t:Q", format=".2f"), alt.Tooltip("distance:Q", format=".1f")],
            )
            .transform_filter(f"datum.estimator == {json.dumps(name)} || datum.estimator == ''")
            .transform_calculate(series="datum.estimator == '' ? 'truth' : 'estimate'")
            .add_params(zoom)
            .properties(width=PANEL_WIDTH, height=140, title=f"{name}{' (smoothed)' if smoothed else ''}")
        )
        if k == 0:
            panel = panel.add_params(pick_object)
        panels.append(panel)
    return json.dumps(alt.vconcat(*panels, data=data, spacing=8).to_dict())
