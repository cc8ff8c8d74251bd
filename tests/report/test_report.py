"""`fuzzyh-batch report` on synthetic runs with exact truth: injected bias and removed
detections show up in the numbers, files and terminal table."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from support_report_run import make_run

from fuzzyh_batch.cli.main import cli
from fuzzyh_batch.report.build import ReportConfig, make_report, write_report
from fuzzyh_batch.report.data import ReportError
from fuzzyh_batch.report.matching import MatchConfig, iou_matrix, match_frame
from fuzzyh_batch.report.render import markdown
from fuzzyh_batch.runner.outputs import AtomicOutputs
from fuzzyh_batch.types import Detections, DistanceEstimates, Frame, FrameResult, RecordingInfo
from fuzzyh_batch.writers.csv_writer import CsvParams, CsvWriter


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    return make_run(tmp_path_factory.mktemp("full"))


def test_injected_bias_shows_per_estimator_and_band(full_run):
    report = make_report(full_run, full_run.parent / "truth.csv")
    acc = report.accuracy
    assert acc.truth_count == 2 * 40 * 3
    assert acc.matched == acc.truth_count  # every person found, tiny far ones by foot point
    assert acc.matched_by_foot > 0
    assert acc.recall == 1.0
    false_positives = 2 * 4  # one every 10th frame of 40, two recordings
    assert acc.precision == pytest.approx(acc.truth_count / (acc.truth_count + false_positives))

    biased, exact = acc.errors["biased"], acc.errors["exact"]
    assert biased.n == exact.n == acc.truth_count
    assert biased.bias_pct == pytest.approx(5.0, abs=0.01)
    assert biased.mae_pct == pytest.approx(5.0, abs=0.01)
    assert biased.min_abs_pct == pytest.approx(5.0, abs=0.01) and biased.max_abs_pct == pytest.approx(5.0, abs=0.01)
    assert biased.bias > 0 and biased.rmse >= biased.mae
    assert abs(exact.bias_pct) < 0.3 and 0.5 < exact.mae_pct < 1.2  # 1 % noise: MAE ~ 0.8 %
    for band in acc.bands:
        if band.lo >= 200:
            assert band.truth_count > 0 and band.recall == 1.0
            assert band.errors["biased"].bias_pct == pytest.approx(5.0, abs=0.01)
            # 5 % of the band's distances, in metres
            assert band.lo * 0.05 - 0.1 <= band.errors["biased"].mae <= band.hi * 0.05 + 0.1
    assert [b.label for b in acc.bands] == ["0-200 m", "200-400 m", "400-600 m", "600-800 m", "800-1000 m"]


def test_recall_drops_when_detections_are_removed(tmp_path, full_run):
    dropped = make_run(tmp_path, drop=0.25)
    acc = make_report(dropped, tmp_path / "truth.csv").accuracy
    full = make_report(full_run, full_run.parent / "truth.csv").accuracy
    assert full.recall == 1.0
    assert 0.65 < acc.recall < 0.85
    assert acc.matched == acc.detection_count - 8  # every kept person still matched; only the FPs are not
    assert acc.errors["biased"].bias_pct == pytest.approx(5.0, abs=0.01)  # accuracy of what is found is unchanged


def test_report_files_and_plots(tmp_path, full_run):
    report = make_report(full_run, full_run.parent / "truth.csv")
    path = write_report(report, tmp_path / "rep")
    text = path.read_text()
    assert path.name == "report.md"
    for heading in ("## Detection", "## Accuracy over all distances", "## Accuracy per distance band", "## Plots", "## Definitions"):
        assert heading in text
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    names = {p.split("/")[-1] for p in images}
    assert {"estimate_vs_truth_exact.png", "estimate_vs_truth_biased.png", "error_vs_distance.png",
            "distance_over_time_trip-a.png", "distance_over_time_trip-b.png"} <= names  # fmt: skip
    for rel in images:
        data = (tmp_path / "rep" / rel).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    row = next(line for line in text.splitlines() if line.startswith("| biased |"))
    assert "| 5.00 |" in row  # bias % column
    metrics = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert metrics["accuracy"]["biased"]["bias_pct"] == pytest.approx(5.0, abs=0.01)
    assert metrics["detection"]["recall"] == 1.0


def test_without_truth_distributions_and_disagreement(tmp_path, full_run):
    report = make_report(full_run)
    assert report.accuracy is None
    assert set(report.distributions) == {"exact", "biased"}
    d = report.distributions["biased"]
    assert d.rows == d.valid == 240 + 8
    assert d.minimum == pytest.approx(60 * 1.05)  # the false detections
    assert 100 < d.p05 < d.median < d.maximum < 1000 * 1.05
    (dis,) = report.disagreements
    assert (dis.a, dis.b) == ("exact", "biased")
    assert dis.mean_diff < 0  # exact - biased: the biased one is longer
    assert dis.mean_rel_pct == pytest.approx(100 * 0.05 / 1.025, abs=0.2)
    path = write_report(report, tmp_path / "rep")
    text = path.read_text()
    assert "## Disagreement between estimators" in text and "distance_histogram.png" in text
    assert "| mean \\|d\\| m |" in text  # a | inside a cell would split the Markdown column
    assert "## Accuracy" not in text


@pytest.mark.e2e
def test_cli_prints_the_main_table(tmp_path, full_run):
    out = tmp_path / "rep"
    result = CliRunner().invoke(cli, ["report", str(full_run), "--truth", str(full_run.parent / "truth.csv"), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "recall 100.0 %" in result.output
    line = next(line for line in result.output.splitlines() if line.startswith("biased "))
    assert "5.00" in line.split()
    assert (out / "report.md").exists()
    result = CliRunner().invoke(cli, ["report", str(full_run), "-o", str(out), "--bands", "0,500,1000"])
    assert result.exit_code == 0 and "Disagreement between estimators" in result.output


def test_user_errors_are_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    result = CliRunner().invoke(cli, ["report", str(tmp_path / "empty"), "-o", str(tmp_path / "r")])
    assert result.exit_code == 2 and "no results CSV found" in result.output
    run = make_run(tmp_path, recordings=("x",), frames=3)
    (tmp_path / "bad_truth.csv").write_text("recording,frame\nx,0\n")
    result = CliRunner().invoke(cli, ["report", str(run), "--truth", str(tmp_path / "bad_truth.csv"), "-o", str(tmp_path / "r")])
    assert result.exit_code == 2 and "not a truth file" in result.output
    assert len(result.output.strip().splitlines()) == 1
    with pytest.raises(ReportError, match="increasing"):
        ReportConfig(bands=(0, 400, 200))
    (run / "manifest.json").write_text("[1, 2]")
    with pytest.raises(ReportError, match="expected a JSON object"):
        make_report(run)


def test_matching_prefers_best_iou_and_falls_back_to_foot_points():
    a = np.array([[0, 0, 10, 10], [20, 20, 30, 30]], float)
    b = np.array([[0, 0, 10, 5], [25, 20, 35, 30]], float)
    np.testing.assert_allclose(iou_matrix(a, b), [[0.5, 0], [0, 50 / 150]])
    cfg = MatchConfig(iou_threshold=0.3)
    # two detections overlap one truth: the better one wins, the other stays unmatched
    dets = np.array([[0, 0, 10, 10], [1, 0, 11, 10]], float)
    pairs = match_frame(dets, np.array([[5, 10], [6, 10]], float), np.array([[1, 0, 11, 10]], float), np.array([[6, 10]], float), cfg)
    assert pairs == [(1, 0, False)]
    # 3-px boxes shifted by 1.5 px: IoU too low, foot points close -> matched by foot
    tiny_d = np.array([[100, 100, 101.2, 103]], float)
    tiny_t = np.array([[101.0, 100.5, 102.2, 103.5]], float)
    assert iou_matrix(tiny_d, tiny_t)[0, 0] < 0.3
    pairs = match_frame(tiny_d, np.array([[100.6, 103]]), tiny_t, np.array([[101.6, 103.5]]), cfg)
    assert pairs == [(0, 0, True)]
    # far apart tiny boxes do not match
    assert match_frame(tiny_d, np.array([[100.6, 103]]), tiny_t + 20, np.array([[121.6, 123.5]]), cfg) == []


def test_each_results_file_is_read_once_however_it_is_named(tmp_path, monkeypatch):
    run = make_run(tmp_path, recordings=("x",), frames=5)
    monkeypatch.chdir(tmp_path)  # RUN_DIR given relative, the manifest has absolute paths
    report = make_report(run.relative_to(tmp_path))
    assert len(report.run.files) == 1
    assert len(report.run.detections) == 5 * 3 + 1
    # a run folder that was moved: the manifest's paths are stale, the folder's files count
    moved = tmp_path / "moved"
    run.rename(moved)
    assert len(make_report(moved).run.detections) == 5 * 3 + 1


def test_a_recording_without_detections_counts_its_truth_as_missed(tmp_path):
    run = make_run(tmp_path, recordings=("seen", "blind"), frames=4, fp_every=0)
    # the blind recording's CSV has its header only, as the csv writer leaves it
    header = (run / "blind.csv").read_text().splitlines()[0]
    (run / "blind.csv").write_text(header + "\n")
    acc = make_report(run, tmp_path / "truth.csv").accuracy
    assert acc.truth_count == 2 * 4 * 3 and acc.matched == 4 * 3
    assert acc.recall == pytest.approx(0.5) and acc.precision == 1.0


def test_per_recording_table(tmp_path):
    run = make_run(tmp_path, recordings=("good", "poor"), frames=10, fp_every=0)
    # the poor recording lost every second detection
    lines = (run / "poor.csv").read_text().splitlines()
    (run / "poor.csv").write_text("\n".join(lines[:1] + lines[1::2]) + "\n")
    report = make_report(run, tmp_path / "truth.csv")
    good, poor = report.recordings
    assert (good.recording, good.recall, good.precision) == ("good", 1.0, 1.0)
    assert poor.recording == "poor" and poor.recall == pytest.approx(0.5, abs=0.04)
    assert poor.errors["biased"].bias_pct == pytest.approx(5.0, abs=0.01)
    text = markdown(report, tmp_path)
    assert "## Per recording" in text and "| poor |" in text


def test_results_written_with_another_delimiter_are_read(tmp_path):
    run = make_run(tmp_path, recordings=("x",), frames=3, fp_every=0)
    text = (run / "x.csv").read_text()
    (run / "x.csv").write_text(text.replace(",", ";"))
    acc = make_report(run, tmp_path / "truth.csv").accuracy
    assert acc.matched == acc.truth_count == 9
    assert acc.errors["biased"].bias_pct == pytest.approx(5.0, abs=0.01)


def test_bias_and_recall_on_the_scenario_generators_truth(tmp_path):
    """The paper-site scenario's own truth.csv; detections are its boxes, one estimator is the
    truth, one is 5 % long; dropping every 4th detection shows in recall."""
    result = CliRunner().invoke(cli, ["-q", "synth", "paper-site", "-o", str(tmp_path / "scn"), "--duration", "0.5", "--format", "truth"])
    assert result.exit_code == 0, result.output
    with open(tmp_path / "scn" / "truth.csv", newline="") as f:
        truth = list(csv.DictReader(f))
    by_frame: dict[tuple[str, int], list[dict]] = {}
    for row in truth:
        by_frame.setdefault((row["recording"], int(row["frame"])), []).append(row)

    def run(name: str, keep) -> Path:
        out = tmp_path / name
        outputs = AtomicOutputs(out)
        writer = CsvWriter(CsvParams())
        recording = truth[0]["recording"]
        writer.open(RecordingInfo(recording, None, "t", ["truth", "long"]), outputs)
        k = 0
        for (rec, i), rows in sorted(by_frame.items()):
            rows = [r for r in rows if keep((k := k + 1))]
            boxes = [[float(r[c]) for c in ("x1", "y1", "x2", "y2")] for r in rows]
            d = np.array([float(r["distance_m"]) for r in rows])
            frame = Frame(rec, i, round(float(rows[0]["timestamp_s"]) * 1e9) if rows else 0, np.zeros((1, 1), np.uint8))
            writer.write(FrameResult(frame, Detections(boxes, track_id=[int(r["object"]) for r in rows]), None,
                                     {"truth": DistanceEstimates("truth", d), "long": DistanceEstimates("long", d * 1.05)}))  # fmt: skip
        writer.close()
        outputs.commit()
        return out

    full = make_report(run("full", lambda k: True), tmp_path / "scn" / "truth.csv").accuracy
    assert full.recall == 1.0 and full.precision == 1.0
    assert full.errors["long"].bias_pct == pytest.approx(5.0, abs=0.01)
    assert full.errors["truth"].max_abs < 0.01
    for band in full.bands:
        if band.truth_count:
            assert band.errors["long"].bias_pct == pytest.approx(5.0, abs=0.01)
    thinned = make_report(run("thinned", lambda k: k % 4 != 0), tmp_path / "scn" / "truth.csv").accuracy
    assert thinned.recall == pytest.approx(0.75, abs=0.01) and thinned.precision == 1.0


def test_objects_whose_feet_a_nearer_object_hides_count_for_recall_but_not_for_distance_errors():
    from fuzzyh_batch.report.data import Table
    from fuzzyh_batch.report.matching import hidden_feet, match
    from fuzzyh_batch.report.metrics import accuracy

    # one frame: a far person (900 m) whose feet are inside a near person's box (500 m), and a
    # third person apart; detections on all three, the hidden one with a wildly wrong distance
    boxes = np.array([[100, 50, 104, 62], [99, 55, 109, 80], [200, 50, 204, 62]], dtype=float)
    foot = np.c_[(boxes[:, 0] + boxes[:, 2]) / 2, boxes[:, 3]]

    def table(**extra):
        n = len(boxes)
        return Table(np.array(["r"] * n, dtype=object), np.zeros(n, dtype=int), np.zeros(n), np.arange(n), boxes, foot, **extra)

    truth = table(distance_m=np.array([900.0, 500.0, 900.0]))
    dets = table(distances={"h": np.array([300.0, 500.0, 910.0])})
    assert hidden_feet(truth).tolist() == [True, False, False]
    matches = match(dets, truth)
    acc = accuracy(dets, truth, matches, (0.0, 1000.0))
    assert acc.matched == 3 and acc.recall == 1.0 and acc.matched_feet_hidden == 1
    assert acc.errors["h"].n == 2 and acc.errors["h"].max_abs == pytest.approx(10.0)
