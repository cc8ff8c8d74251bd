"""Tables of a report as terminal text and as Markdown."""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Sequence

from fuzzyh_batch.report.metrics import ErrorStats

if TYPE_CHECKING:  # pragma: no cover
    from fuzzyh_batch.report.build import Report


def fmt(value: float | int | None, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, int):
        return str(value)
    return f"{value:.{digits}f}"


def pct(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{100 * value:.1f} %"


def text_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
    line = "  ".join(h.ljust(w) if i == 0 else h.rjust(w) for i, (h, w) in enumerate(zip(header, widths)))
    out = [line, "-" * len(line)]
    for r in rows:
        out.append("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))))
    return "\n".join(out)


def _numeric(cell: str) -> bool:
    text = cell.removesuffix(" %").removesuffix(" m")
    try:
        float(text)
    except ValueError:
        return text == "-"
    return True


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table; columns of numbers right-aligned, `|` in cells escaped."""
    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    numeric = [bool(rows) and all(_numeric(r[i]) for r in rows) for i in range(len(header))]
    out = ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "|".join("---:" if n else "---" for n in numeric) + "|"]
    out += ["| " + " | ".join(cell(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


ERROR_HEADER = ["estimator", "n", "MAE m", "RMSE m", "bias m", "max m", "min m", "MAE %", "RMSE %", "bias %", "max %", "min %"]


def error_cells(s: ErrorStats) -> list[str]:
    return [
        str(s.n), fmt(s.mae), fmt(s.rmse), fmt(s.bias), fmt(s.max_abs), fmt(s.min_abs),
        fmt(s.mae_pct, 2), fmt(s.rmse_pct, 2), fmt(s.bias_pct, 2), fmt(s.max_abs_pct, 2), fmt(s.min_abs_pct, 2),
    ]  # fmt: skip


def accuracy_tables(report: "Report") -> list[tuple[str, list[str], list[list[str]]]]:
    acc = report.accuracy
    overall = [[name, *error_cells(s)] for name, s in acc.errors.items()]
    band_header = ["band", "truth", "matched", "recall", *ERROR_HEADER]
    bands = []
    for b in acc.bands:
        for name, s in b.errors.items():
            bands.append([b.label, str(b.truth_count), str(b.matched), pct(b.recall), name, *error_cells(s)])
    rec_header = ["recording", "truth", "detections", "recall", "precision", *(f"{e} MAE %" for e in acc.errors), *(f"{e} bias %" for e in acc.errors)]
    recs = [
        [r.recording, str(r.truth_count), str(r.detection_count), pct(r.recall), pct(r.precision),
         *(fmt(s.mae_pct, 2) for s in r.errors.values()), *(fmt(s.bias_pct, 2) for s in r.errors.values())]
        for r in report.recordings
    ]  # fmt: skip
    return [
        ("Accuracy over all distances", ERROR_HEADER, overall),
        ("Accuracy per distance band", band_header, bands),
        ("Per recording", rec_header, recs),
    ]


TRACKING_HEADER = ["recording", "truth rows", "objects", "tracks", "MOTA", "IDF1", "IDP", "IDR", "ID switches", "per 1000", "FP", "misses", "frag.", "left out"]
SMOOTHING_HEADER = ["recording", "estimator", "n", "raw median %", "smoothed median %", "smoothed / raw", "raw MAE %", "smoothed MAE %", "raw p95 %", "smoothed p95 %"]


def tracking_rows(report: "Report") -> list[list[str]]:
    t = report.tracking
    rows = []
    for r in [*t.recordings, *([t.overall] if t.overall is not None and len(t.recordings) > 1 else [])]:
        rows.append([
            r.recording, str(r.truth_rows), str(r.unique_objects), str(r.tracks), pct(r.mota), fmt(r.idf1, 3), fmt(r.idp, 3),
            fmt(r.idr, 3), str(r.switches), fmt(r.switches_per_1000, 2), str(r.false_positives), str(r.misses),
            str(r.fragmentations), ", ".join(r.excluded_objects) or "-",
        ])  # fmt: skip
    return rows


def smoothing_table_rows(report: "Report") -> list[list[str]]:
    return [
        [s.recording, s.estimator, str(s.n), fmt(s.raw_median_pct, 2), fmt(s.smoothed_median_pct, 2), fmt(s.ratio, 2),
         fmt(s.raw_mae_pct, 2), fmt(s.smoothed_mae_pct, 2), fmt(s.raw_p95_pct, 2), fmt(s.smoothed_p95_pct, 2)]
        for s in report.tracking.smoothing
    ]  # fmt: skip


TRACKING_DEFINITIONS = """Tracking (motmetrics, CLEAR MOT and identity metrics): hypotheses are the detections with a track id;
candidate pairs are those of the matching above. A true row whose whole body is hidden behind nearer
objects is left out (hidden rows: {hidden}); a person hidden longer than {limit:g} s at a stretch is left out
altogether ("left out"), with the tracked detections matched to them. MOTA = 1 - (misses + false positives
+ identity switches) / true rows; IDF1 = 2 IDTP / (2 IDTP + IDFP + IDFN) over the best one-to-one pairing
of tracks with true objects; per 1000 = identity switches per 1000 true rows. Smoothed / raw: median
|error| of the smoothed distances over that of the raw ones, on the same matched detections."""


def truth_tables(report: "Report") -> list[tuple[str, list[str], list[list[str]]]]:
    """Every table of a report with truth: accuracy, and with tracks, tracking and raw
    against smoothed distances (title, header, rows)."""
    tables = accuracy_tables(report)
    if report.tracking.overall is not None:
        tables.append(("Tracking", TRACKING_HEADER, tracking_rows(report)))
    if report.tracking.smoothing:
        tables.append(("Raw against smoothed distances", SMOOTHING_HEADER, smoothing_table_rows(report)))
    return tables


DIST_HEADER = ["estimator", "rows", "valid", "mean m", "min m", "p5 m", "median m", "p95 m", "max m"]
DISAGREE_HEADER = ["a - b", "n", "mean m", "mean |d| m", "median |d| m", "max |d| m", "mean |d| %"]


def distribution_rows(report: "Report") -> list[list[str]]:
    return [
        [n, str(d.rows), str(d.valid), fmt(d.mean), fmt(d.minimum), fmt(d.p05), fmt(d.median), fmt(d.p95), fmt(d.maximum)]
        for n, d in report.distributions.items()
    ]


def disagreement_rows(report: "Report") -> list[list[str]]:
    return [
        [f"{d.a} - {d.b}", str(d.n), fmt(d.mean_diff), fmt(d.mean_abs_diff), fmt(d.median_abs_diff), fmt(d.max_abs_diff), fmt(d.mean_rel_pct, 2)]
        for d in report.disagreements
    ]


def detection_summary(report: "Report") -> str:
    acc = report.accuracy
    return (
        f"detection: recall {pct(acc.recall)} ({acc.matched} of {acc.truth_count} true objects matched, "
        f"{acc.matched_by_foot} by foot point), precision {pct(acc.precision)} "
        f"({acc.matched} of {acc.detection_count} detections)"
        + (
            f"; {acc.matched_feet_hidden} matches of objects whose feet a nearer object hides are left out of the distance errors"
            if acc.matched_feet_hidden
            else ""
        )
    )


def terminal(report: "Report") -> str:
    """The main tables, for the terminal."""
    run = report.run
    parts = [
        f"run {run.directory}: {len(run.files)} CSV file(s), {len(run.detections)} detections, "
        f"estimators {', '.join(run.detections.estimators) or '(none)'}"
    ]
    parts += [f"note: {n}" for n in report.notes]
    if report.accuracy is not None:
        parts.append(detection_summary(report))
        for title, header, rows in accuracy_tables(report)[:1]:
            parts += ["", title, text_table(header, rows)]
        band_rows = [[b.label, str(b.truth_count), pct(b.recall)] + [fmt(b.errors[e].mae_pct, 2) for e in b.errors] for b in report.accuracy.bands]
        names = list(report.accuracy.errors)
        parts += ["", "MAE % per distance band", text_table(["band", "truth", "recall", *names], band_rows)]
    else:
        parts += ["", "Distances (no truth given)", text_table(DIST_HEADER, distribution_rows(report))]
    if report.tracking.overall is not None:
        parts += ["", "Tracking", text_table(TRACKING_HEADER, tracking_rows(report))]
    if report.tracking.smoothing:
        rows = [r for r in smoothing_table_rows(report) if r[0] == "all"]
        parts += ["", "Raw against smoothed distances (all recordings)", text_table(SMOOTHING_HEADER, rows)]
    if report.disagreements:
        parts += ["", "Disagreement between estimators", text_table(DISAGREE_HEADER, disagreement_rows(report))]
    return "\n".join(parts)


DEFINITIONS = """\
e = estimate - true distance, over matched (detection, true object) pairs where the estimator gave
a distance; p = 100 e / true distance. MAE = mean |e|, RMSE = sqrt(mean e^2), bias = mean e (positive:
the estimator overestimates), max / min = largest / smallest |e|; the % columns are the same on p.
n = pairs with a distance. A band holds the pairs whose *true* distance is in [low, high).
Recall = matched true objects / true objects; precision = matched detections / detections.
Matching: per frame, greedy by IoU >= {iou} (best first), then, for boxes under {tiny} px tall, by
foot-point distance <= max({foot} px, half the true box height). Disagreement: d = a - b on the
detections where both estimators gave a distance; |d| % is relative to the mean of a and b."""


def markdown(report: "Report", out_dir) -> str:
    run = report.run
    m = report.config.match
    lines = ["# fuzzyh-batch report", ""]
    lines += [
        f"- run folder: `{run.directory}`",
        f"- results files: {', '.join(f'`{p.name}`' for p in run.files)}",
        f"- recordings: {', '.join(run.recordings) or '(none)'}",
        f"- detections: {len(run.detections)}",
        f"- estimators: {', '.join(run.detections.estimators) or '(none)'}",
    ]
    if report.truth_path is not None:
        lines.append(f"- truth: `{report.truth_path}` ({len(report.truth)} true objects in the run's recordings)")
    lines += [f"- note: {n}" for n in report.notes]
    if report.accuracy is not None:
        lines += ["", "## Detection", "", detection_summary(report).replace("detection: ", "").capitalize() + "."]
        for title, header, rows in truth_tables(report):
            lines += ["", f"## {title}", "", markdown_table(header, rows)]
    lines += ["", "## Distances", "", markdown_table(DIST_HEADER, distribution_rows(report))]
    if report.disagreements:
        lines += ["", "## Disagreement between estimators", "", markdown_table(DISAGREE_HEADER, disagreement_rows(report))]
    if report.plots:
        lines += ["", "## Plots"]
        for plot in report.plots:
            rel = os.path.relpath(plot.path, out_dir)
            lines += ["", f"### {plot.title}", "", f"![{plot.title}]({rel})"]
    lines += ["", "## Definitions", "", DEFINITIONS.format(iou=m.iou_threshold, tiny=m.tiny_box_px, foot=m.foot_tolerance_px), ""]
    if report.tracking.overall is not None:
        from fuzzyh_batch.report.tracking import HIDDEN_LIMIT_S

        lines += [TRACKING_DEFINITIONS.format(hidden=report.tracking.overall.hidden_rows, limit=HIDDEN_LIMIT_S), ""]
    return "\n".join(lines)
