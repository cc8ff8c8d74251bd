"""The README's demo end to end: synthetic paper site, calibration from its marks, every
estimator, the report; FuzzyH must beat the single homography at long range."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fuzzyh_batch.report.build import ReportConfig, make_report, write_report

PIPELINES = Path(__file__).resolve().parents[2] / "pipelines"
ESTIMATORS = ["h400_950", "multi_h", "fuzzyh", "pinhole", "gauge"]


@pytest.mark.e2e
def test_demo_reports_every_estimator_and_fuzzyh_beats_the_single_homography(tmp_path, demo_run):
    out = demo_run.folder
    assert demo_run.exit_code == 0, demo_run.output
    assert f"review page: {out / 'report' / 'index.html'}" in demo_run.output
    metrics = json.loads((out / "report" / "metrics.json").read_text())
    assert sorted(metrics["accuracy"]) == sorted(ESTIMATORS)
    assert all(metrics["accuracy"][name]["n"] > 0 for name in ESTIMATORS)
    report_md = (out / "report" / "report.md").read_text()
    assert all(name in report_md for name in ESTIMATORS)
    assert (out / "run" / "paper-site.mcap").exists() and (out / "run" / "manifest.json").exists()

    # the paper's range, 400-950 m, as one band
    long_range = make_report(out / "run", out / "scenario" / "truth.csv", ReportConfig(bands=(400.0, 950.0)))
    band = write_report(long_range, tmp_path / "long-range")
    band_metrics = json.loads((band.parent / "metrics.json").read_text())["bands"][0]["accuracy"]
    assert band_metrics["fuzzyh"]["max_abs"] < band_metrics["h400_950"]["max_abs"]


def test_every_shipped_pipeline_is_valid(tmp_path, video_factory):
    """Each pipeline under pipelines/ loads: stages, parameters and keys are right (the inputs
    and calibration it names are made by the demo, so files are not checked here)."""
    from fuzzyh_batch.pipeline import load_pipeline

    files = sorted(PIPELINES.glob("*.yaml"))
    assert {f.stem for f in files} >= {"paper-site", "compare-estimators", "video", "rosbag1", "rosbag2"}
    for path in files:
        pipeline = load_pipeline(path, check_files=False)
        assert pipeline.estimators, path
