"""`report --truth FILE.json`: OpenLABEL ground truth, the distance of each labelled box from
its object's 3D cuboid (ground range from the camera), matched to the run's frames by time."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from support_openlabel import CameraStream, LabelledFrame, Thing, corners, rotation_base, write_openlabel

from fuzzyh_batch.report.build import ReportConfig, make_report
from fuzzyh_batch.report.data import ReportError
from fuzzyh_batch.writers.csv_writer import csv_columns

CAMERA = CameraStream("ir_center", (640, 480), 3535.0, position=(0.5, 0.2, 3.5), rotation=rotation_base(2.2))
PERSON = (0.5, 0.5, 1.75)


def labelled(tmp_path: Path, cuboid_in_last: bool = True) -> tuple[Path, list[LabelledFrame]]:
    frames = [
        LabelledFrame(12 + i, f"1631441453.{300465560 + i * 100000000}", [
            Thing("person0001", "person", (450.0 + 10 * i, -0.4, 0.875), cuboid=cuboid_in_last or i < 2),
            Thing("bicycle0001", "bicycle", (300.0, 3.0, 0.5), (1.8, 0.5, 1.0)),
        ])
        for i in range(3)
    ]  # fmt: skip
    return write_openlabel(tmp_path / "labels.json", [CAMERA], frames), frames


def box(centre, size=PERSON) -> list[float]:
    uv = CAMERA.project(corners(centre, size))
    return [*uv.min(axis=0), *uv.max(axis=0)]


def results(run: Path, rows: list[tuple[str, int, str, list[float], float]]) -> Path:
    """Results CSVs as the csv writer names them (one per recording, one estimator 'h')."""
    run.mkdir(parents=True, exist_ok=True)
    for recording in dict.fromkeys(r[0] for r in rows):
        with open(run / f"{recording}.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(csv_columns(["h"]))
            for k, (rec, index, t, (x1, y1, x2, y2), d) in enumerate(rows):
                if rec == recording:
                    w.writerow([rec, index, t, k, "person", 1.0, x1, y1, x2, y2, (x1 + x2) / 2, y2, 1, "", d])
    return run


def test_distances_are_ground_ranges_from_the_camera_to_the_cuboids(tmp_path):
    labels, frames = labelled(tmp_path)
    # the run saw frames 0 and 2 of the sequence (as the images reader numbers them), with
    # timestamps from the file names; in frame 1 the detector found nothing
    run = results(tmp_path / "run", [
        ("ir_center", 0, frames[0].timestamp, box((450.0, -0.4, 0.875)), 455.0),
        ("ir_center", 2, frames[2].timestamp, box((470.0, -0.4, 0.875)), 465.0),
    ])  # fmt: skip
    report = make_report(run, labels)
    truth = report.truth
    assert len(truth) == 3  # the person in each frame; the bicycle is not a person
    assert truth.object.tolist() == ["person0001"] * 3
    expected = [math.hypot(450.0 + 10 * i - 0.5, -0.4 - 0.2) for i in range(3)]  # from the camera at x 0.5, y 0.2
    np.testing.assert_allclose(truth.distance_m, expected, rtol=1e-12)
    assert truth.frame.tolist()[0] == 0 and truth.frame.tolist()[2] == 2 and truth.frame[1] < 0  # frame 1: no row
    acc = report.accuracy
    assert acc.truth_count == 3 and acc.matched == 2 and acc.recall == pytest.approx(2 / 3)
    assert acc.errors["h"].n == 2
    assert acc.errors["h"].bias == pytest.approx(np.mean([455.0 - expected[0], 465.0 - expected[2]]))
    assert any("2 of 3 labelled frames matched to result rows by timestamp" in n for n in report.notes)
    every = make_report(run, labels, ReportConfig(truth_labels=None))
    assert every.accuracy.truth_count == 6  # with the bicycle's boxes


def test_a_box_without_a_cuboid_counts_for_recall_only(tmp_path):
    labels, frames = labelled(tmp_path, cuboid_in_last=False)
    rows = [("seq", i, frames[i].timestamp, box((450.0 + 10 * i, -0.4, 0.875)), 450.0 + 10 * i) for i in range(3)]
    report = make_report(results(tmp_path / "run", rows), labels)
    assert report.accuracy.matched == 3 and report.accuracy.errors["h"].n == 2
    assert np.isnan(report.truth.distance_m[2])
    assert any("1 of 3 labelled boxes have no 3D cuboid" in n for n in report.notes)


def test_frame_numbers_when_no_time_matches(tmp_path):
    """A reader whose times are not the file's (e.g. fps: frame i at i/fps): the OpenLABEL frame
    numbers are taken as the run's frame indices."""
    labels, _ = labelled(tmp_path)
    rows = [("seq", 12 + i, f"{i * 0.04:.9f}", box((450.0 + 10 * i, -0.4, 0.875)), 450.0) for i in range(3)]
    report = make_report(results(tmp_path / "run", rows), labels)
    assert report.accuracy.matched == 3
    assert any("its frame numbers are taken as the run's frame indices" in n for n in report.notes)


def test_which_recording_and_stream(tmp_path):
    labels, frames = labelled(tmp_path)
    rows = [(rec, 0, frames[0].timestamp, box((450.0, -0.4, 0.875)), 450.0) for rec in ("a", "b")]
    run = results(tmp_path / "run", rows)
    with pytest.raises(ReportError, match=r"labels one recording and the run has 2 \(a, b\): name it with --truth-recording"):
        make_report(run, labels)
    assert make_report(run, labels, ReportConfig(truth_recording="b")).accuracy.matched == 1
    with pytest.raises(ReportError, match="--truth-recording 'c' is not a recording of the run"):
        make_report(run, labels, ReportConfig(truth_recording="c"))
    from fuzzyh_batch.labels import LabelsError

    with pytest.raises(LabelsError, match="stream 'rgb_center': no such stream; camera streams: ir_center"):
        make_report(run, labels, ReportConfig(truth_stream="rgb_center", truth_recording="a"))
    with pytest.raises(ReportError, match="has no 2D boxes of train to score against"):
        make_report(run, labels, ReportConfig(truth_labels=("train",), truth_recording="a"))


def test_a_json_truth_that_is_not_openlabel(tmp_path):
    labels, frames = labelled(tmp_path)
    run = results(tmp_path / "run", [("a", 0, frames[0].timestamp, box((450.0, -0.4, 0.875)), 450.0)])
    coco = tmp_path / "coco.json"
    coco.write_text('{"images": [], "annotations": []}')
    with pytest.raises(ReportError, match="coco.json: a JSON truth file must be OpenLABEL"):
        make_report(run, coco)
