"""`report` on a run with a tracker: tracking metrics (motmetrics) and raw against smoothed."""

from __future__ import annotations

import json

import numpy as np
import pytest

from support_report_run import make_run

from fuzzyh_batch.report.build import make_report, write_report
from fuzzyh_batch.report.data import Table
from fuzzyh_batch.report.tracking import hidden_rows, long_hidden_objects


@pytest.fixture(scope="module")
def tracked_run(tmp_path_factory):
    return make_run(tmp_path_factory.mktemp("tracked"), tracked=True)


def test_a_clean_tracked_run_scores_perfect_identity(tracked_run):
    report = make_report(tracked_run, tracked_run.parent / "truth.csv")
    overall = report.tracking.overall
    assert [r.recording for r in report.tracking.recordings] == ["trip-a", "trip-b"]
    assert overall.truth_rows == 2 * 40 * 3 and overall.unique_objects == 6 and overall.tracks == 6
    assert overall.switches == 0 and overall.idf1 == pytest.approx(1.0)
    # the hot spot every 10th frame never became a track: no false positive
    assert overall.false_positives == 0 and overall.mota == pytest.approx(1.0)


def test_smoothing_shows_in_the_raw_against_smoothed_table(tracked_run, tmp_path):
    report = make_report(tracked_run, tracked_run.parent / "truth.csv")
    rows = {(r.recording, r.estimator): r for r in report.tracking.smoothing}
    exact, biased = rows[("all", "exact")], rows[("all", "biased")]
    assert exact.n == 240 and exact.ratio < 0.8  # 1 % noise on a smooth approach: smoothed is better
    assert biased.raw_median_pct == pytest.approx(5.0, abs=0.01)
    assert biased.smoothed_median_pct == pytest.approx(5.0, abs=0.2)  # a bias stays a bias
    path = write_report(report, tmp_path / "report")
    text = path.read_text()
    assert "## Tracking" in text and "## Raw against smoothed distances" in text
    assert (tmp_path / "report" / "raw_vs_smoothed.png").stat().st_size > 1000
    metrics = json.loads((tmp_path / "report" / "metrics.json").read_text())
    assert metrics["tracking"]["overall"]["idf1"] == pytest.approx(1.0) and metrics["smoothing"][0]["recording"] == "all"


def test_a_run_without_tracks_has_no_tracking_section(tmp_path):
    run = make_run(tmp_path)
    report = make_report(run, tmp_path / "truth.csv")
    assert report.tracking.overall is None and report.tracking.smoothing == []


def truth_table(frames: int, fps: float, hidden_frames: range) -> Table:
    """Person 1 stands at 300 m; person 2 at 400 m is behind them (box inside theirs) in
    ``hidden_frames``, beside them otherwise."""
    rec, frame, t, obj, boxes, dist = [], [], [], [], [], []
    for i in range(frames):
        for o, d, box in ((1, 300.0, (100, 100, 110, 130)), (2, 400.0, (102, 105, 108, 125) if i in hidden_frames else (130, 105, 136, 125))):
            rec.append("r"), frame.append(i), t.append(i / fps), obj.append(str(o)), boxes.append(box), dist.append(d)
    xyxy = np.array(boxes, dtype=float)
    foot = np.c_[(xyxy[:, 0] + xyxy[:, 2]) / 2, xyxy[:, 3]]
    return Table(np.array(rec, dtype=object), np.array(frame), np.array(t), np.array(obj, dtype=object), xyxy, foot, distance_m=np.array(dist))


@pytest.mark.parametrize(("hidden", "left_out"), [(range(10, 40), set()), (range(10, 80), {("r", "2")})])
def test_people_hidden_longer_than_two_seconds_are_left_out(hidden, left_out):
    truth = truth_table(100, 25.0, hidden)  # 1.2 s or 2.8 s behind person 1
    h = hidden_rows(truth)
    assert h.sum() == len(hidden) and set(truth.frame[h].tolist()) == set(hidden)
    assert long_hidden_objects(truth, h) == left_out
