"""Building a report from a run folder (and optionally a truth file) and writing it out."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from fuzzyh_batch.report import plots as plotting
from fuzzyh_batch.report.data import ReportError, Run, Table, load_run, load_truth
from fuzzyh_batch.report.matching import MatchConfig, Matches, match
from fuzzyh_batch.report.metrics import (
    DEFAULT_BANDS,
    Accuracy,
    Disagreement,
    Distribution,
    RecordingAccuracy,
    accuracy,
    disagreements,
    per_recording,
    distribution,
)
from fuzzyh_batch.report.render import markdown
from fuzzyh_batch.report.tracking import TrackingReport, smoothing_rows, tracking_metrics

REPORT_NAME = "report.md"
METRICS_NAME = "metrics.json"


@dataclass(frozen=True)
class ReportConfig:
    bands: tuple[float, ...] = DEFAULT_BANDS
    match: MatchConfig = field(default_factory=MatchConfig)
    max_objects_plotted: int = 6
    # an OpenLABEL truth file: its camera stream, the object types scored, the run's recording it labels
    truth_stream: str | None = None
    truth_labels: tuple[str, ...] | None = ("person",)
    truth_recording: str | None = None

    def __post_init__(self):
        b = self.bands
        if len(b) < 2 or any(not math.isfinite(x) for x in b) or any(hi <= lo for lo, hi in zip(b[:-1], b[1:])):
            raise ReportError(f"distance bands must be two or more increasing numbers (metres), not {list(b)}")


@dataclass
class Report:
    config: ReportConfig
    run: Run
    truth_path: Path | None = None
    truth: Table | None = None
    matches: Matches | None = None
    accuracy: Accuracy | None = None
    recordings: list[RecordingAccuracy] = field(default_factory=list)
    distributions: dict[str, Distribution] = field(default_factory=dict)
    disagreements: list[Disagreement] = field(default_factory=list)
    plots: list[plotting.Plot] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    tracking: TrackingReport = field(default_factory=TrackingReport)


def make_report(run_dir: Path, truth_path: Path | None = None, config: ReportConfig = ReportConfig()) -> Report:
    run = load_run(Path(run_dir))
    report = Report(config, run)
    dets = run.detections
    if run.failed:
        report.notes.append(f"recordings that failed in the run (not in the report): {', '.join(run.failed)}")
    if not dets.estimators:
        report.notes.append("the results have no distance columns (the pipeline had no estimator)")
    report.distributions = {e: distribution(dets.distances[e], config.bands) for e in dets.estimators}
    report.disagreements = disagreements(dets)
    if truth_path is not None:
        truth = _load_truth(Path(truth_path), run, config, report.notes)
        recordings = set(run.recordings)
        in_run = np.array([r in recordings for r in truth.recording.tolist()], dtype=bool)
        missing = sorted(set(truth.recording.tolist()) - recordings)
        if missing:
            report.notes.append(f"truth recordings with no results in the run (left out): {', '.join(missing)}")
        if not in_run.any():
            raise ReportError(f"{truth_path}: no recording of the truth file is in the run ({', '.join(sorted(recordings))})")
        truth = truth.take(in_run)
        report.truth_path, report.truth = Path(truth_path), truth
        report.matches = match(dets, truth, config.match)
        report.accuracy = accuracy(dets, truth, report.matches, config.bands)
        report.recordings = per_recording(dets, truth, report.matches, run.recordings)
        if dets.track is not None:
            per_rec, overall = tracking_metrics(dets, truth, config.match)
            report.tracking = TrackingReport(per_rec, overall, smoothing_rows(dets, truth, report.matches, run.recordings))
    return report


def _load_truth(path: Path, run: Run, config: ReportConfig, notes: list[str]) -> Table:
    """A truth CSV, or an OpenLABEL file (JSON) put on the run's frames."""
    if path.suffix.lower() != ".json":
        return load_truth(path)
    from fuzzyh_batch.labels.coco import load_json
    from fuzzyh_batch.labels.openlabel import is_openlabel
    from fuzzyh_batch.report.openlabel_truth import openlabel_truth

    if not is_openlabel(load_json(path)):
        raise ReportError(f"{path}: a JSON truth file must be OpenLABEL (a top-level 'openlabel' key); else give a truth CSV")

    table, said = openlabel_truth(
        path, run, stream=config.truth_stream, labels=config.truth_labels, recording=config.truth_recording
    )
    notes.extend(said)
    return table


def _jsonable(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def metrics_dict(report: Report) -> dict:
    out = {
        "run": str(report.run.directory),
        "files": [str(p) for p in report.run.files],
        "detections": len(report.run.detections),
        "estimators": report.run.detections.estimators,
        "bands_m": list(report.config.bands),
        "match": asdict(report.config.match),
        "distributions": {k: asdict(v) for k, v in report.distributions.items()},
        "disagreements": [asdict(d) for d in report.disagreements],
        "notes": report.notes,
    }
    acc = report.accuracy
    if acc is not None:
        out["truth"] = str(report.truth_path)
        out["detection"] = {
            "truth_count": acc.truth_count, "detection_count": acc.detection_count, "matched": acc.matched,
            "matched_by_foot": acc.matched_by_foot, "matched_feet_hidden": acc.matched_feet_hidden,
            "recall": acc.recall, "precision": acc.precision,
        }  # fmt: skip
        out["accuracy"] = {k: asdict(v) for k, v in acc.errors.items()}
        out["bands"] = [
            {"band": b.label, "lo": b.lo, "hi": b.hi, "truth_count": b.truth_count, "matched": b.matched,
             "recall": b.recall, "accuracy": {k: asdict(v) for k, v in b.errors.items()}}
            for b in acc.bands
        ]  # fmt: skip
        out["recordings"] = [
            {"recording": r.recording, "truth_count": r.truth_count, "detection_count": r.detection_count,
             "matched": r.matched, "recall": r.recall, "precision": r.precision,
             "accuracy": {k: asdict(v) for k, v in r.errors.items()}}
            for r in report.recordings
        ]  # fmt: skip
        if report.tracking.overall is not None:
            out["tracking"] = {
                "overall": {**asdict(report.tracking.overall), "switches_per_1000": report.tracking.overall.switches_per_1000},
                "recordings": [{**asdict(r), "switches_per_1000": r.switches_per_1000} for r in report.tracking.recordings],
            }
        if report.tracking.smoothing:
            out["smoothing"] = [{**asdict(r), "ratio": r.ratio} for r in report.tracking.smoothing]
    return _jsonable(out)


def write_report(report: Report, out_dir: Path) -> Path:
    """report.md with its PNG plots, and metrics.json, in out_dir; returns report.md's path."""
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"{out_dir}: cannot create the report folder: {exc.strerror}") from None
    dets, cfg = report.run.detections, report.config
    report.plots = []
    if report.accuracy is not None:
        report.plots += plotting.estimate_vs_truth(dets, report.truth, report.matches, out_dir)
        report.plots.append(plotting.error_vs_distance(dets, report.truth, report.matches, cfg.bands, out_dir))
        if report.tracking.smoothing:
            report.plots.append(plotting.raw_vs_smoothed(dets, report.truth, report.matches, out_dir))
    else:
        report.plots.append(plotting.distance_histogram(dets, cfg.bands, out_dir))
    if len(dets):
        report.plots += plotting.distance_over_time(dets, report.truth, report.matches, out_dir, cfg.max_objects_plotted)
    (out_dir / METRICS_NAME).write_text(json.dumps(metrics_dict(report), indent=2) + "\n", encoding="utf-8")
    path = out_dir / REPORT_NAME
    path.write_text(markdown(report, out_dir), encoding="utf-8")
    return path


def parse_bands(text: str | Sequence[float]) -> tuple[float, ...]:
    """Band edges from "0,200,400" (metres)."""
    if not isinstance(text, str):
        return tuple(float(x) for x in text)
    try:
        return tuple(float(x) for x in text.replace(" ", "").split(",") if x)
    except ValueError:
        raise ReportError(f"--bands: expected comma-separated metres such as 0,200,400, not {text!r}") from None
