"""OpenLABEL round trip through the shipped pipelines/openlabel.yaml: a file written with
raillabel (a camera stream, 2D boxes, 3D cuboids, laid out as OSDaR23), `calibrate-camera
--openlabel`, a run with the `boxes` detector and `report --truth` give every estimator's error
against the cuboids' distances."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from support_openlabel import CameraStream, LabelledFrame, Thing, image_name, rotation_base, write_openlabel

from fuzzyh_batch.cli.main import cli

pytestmark = pytest.mark.e2e

PIPELINE = Path(__file__).resolve().parents[2] / "pipelines" / "openlabel.yaml"
SEQUENCE = "1_calibration_1.1"


def lay_out_osdar23(root: Path, camera: CameraStream, frames: list[LabelledFrame]) -> Path:
    """root/pipelines/openlabel.yaml (the shipped one) beside root/osdar23/<sequence>/ with the
    labels file and the camera's frames, as the pipeline expects them; returns the labels file."""
    (root / "pipelines").mkdir(parents=True)
    shutil.copy(PIPELINE, root / "pipelines" / "openlabel.yaml")
    seq = root / "osdar23" / SEQUENCE
    (seq / camera.name).mkdir(parents=True)
    w, h = camera.size
    for f in frames:
        cv2.imwrite(str(seq / camera.name / image_name(camera.name, f)), np.zeros((h, w), np.uint8))
    return write_openlabel(seq / f"{SEQUENCE}_labels.json", [camera], frames)


def invoke(*args: str):
    result = CliRunner().invoke(cli, list(args))
    assert result.exit_code == 0, result.output
    return result


def test_openlabel_round_trip(tmp_path):
    camera = CameraStream("ir_center", (640, 480), 3535.0, position=(0.0, 0.0, 3.5), rotation=rotation_base(2.2))
    frames = [
        LabelledFrame(12 + i, f"1631441453.{300465560 + i * 100000000}", [
            Thing("person0001", "person", (450.0 + 10 * i, -0.4, 0.875)),
            Thing("person0002", "person", (800.0 - 5 * i, 0.6, 0.9), size=(0.5, 0.5, 1.8)),
            Thing("signal0001", "signal", (300.0, -4.0, 2.0), size=(0.4, 0.4, 4.0)),  # not a person: not scored
        ])
        for i in range(3)
    ]  # fmt: skip
    labels = lay_out_osdar23(tmp_path, camera, frames)
    calibration = tmp_path / "osdar23" / "ir_center.calibration.yaml"

    out = invoke("calibrate-camera", "--openlabel", str(labels), "--stream", "ir_center", "-o", str(calibration)).output
    assert "pitch 2.200" in out and "3.5 m above the rails" in out
    cal = yaml.safe_load(calibration.read_text())
    assert cal["camera"]["pitch_deg"] == pytest.approx(2.2, abs=1e-9) and cal["camera"]["height_m"] == 3.5
    assert list(cal["matrices"]) == ["H400-950", "H400-600", "H500-700", "H600-800", "H700-900", "H800-950"]

    invoke("-q", "run", str(tmp_path / "pipelines" / "openlabel.yaml"))
    (results,) = sorted((tmp_path / "osdar23-run").glob("*.csv"))
    rows = results.read_text().splitlines()
    assert len(rows) == 1 + 2 * 3  # two people in three frames; the signal is left out by labels: [person]

    report_dir = tmp_path / "report"
    out = invoke("report", str(tmp_path / "osdar23-run"), "--truth", str(labels), "--stream", "ir_center", "-o", str(report_dir)).output
    assert "recall 100.0 %" in out
    metrics = json.loads((report_dir / "metrics.json").read_text())
    assert metrics["detection"]["matched"] == 6 and metrics["detection"]["precision"] == 1.0
    acc = metrics["accuracy"]
    assert set(acc) == {"homography", "multi_h", "fuzzyh", "pinhole", "gauge"}
    for name in ("homography", "multi_h", "fuzzyh", "gauge"):
        # the box's bottom is the cuboid's nearest bottom edge, 0.25 m before its centre
        assert acc[name]["n"] == 6, name
        assert acc[name]["bias"] == pytest.approx(-0.25, abs=0.05), (name, acc[name])
        assert acc[name]["max_abs"] < 0.35, (name, acc[name])
    assert acc["pinhole"]["n"] == 6 and abs(acc["pinhole"]["bias_pct"]) < 3.0  # heights 1.75 and 1.8 m, assumed 1.75


OSDAR23 = Path(__file__).resolve().parents[1] / "data" / "osdar23" / "1_calibration_1.1_labels_excerpt.json"


def test_openlabel_pipeline_on_real_osdar23_labels(tmp_path):
    """Real OSDaR23 labels (two frames of sequence 1_calibration_1.1) in OSDaR23's layout: the
    infrared camera's frames named as the file's stream entries name them, the boxes found by
    file name, the truth matched by the times in the file names. A person 64 m ahead and 3 m
    left, standing 0.2 m below the rail plane (the cuboid's foot): the plane estimators put
    the box's foot on the rail plane, 3.8 % short; in the other frame the person has no cuboid
    (recall only)."""
    import raillabel

    from fuzzyh_batch.report.build import ReportConfig, make_report

    (tmp_path / "pipelines").mkdir()
    shutil.copy(PIPELINE, tmp_path / "pipelines" / "openlabel.yaml")
    seq = tmp_path / "osdar23" / SEQUENCE
    (seq / "ir_center").mkdir(parents=True)
    labels = seq / f"{SEQUENCE}_labels.json"
    shutil.copy(OSDAR23, labels)
    for frame in raillabel.load(labels).frames.values():
        cv2.imwrite(str(seq / frame.sensors["ir_center"].uri.lstrip("/")), np.zeros((480, 640), np.uint8))
    invoke("calibrate-camera", "--openlabel", str(labels), "--stream", "ir_center", "-o", str(tmp_path / "osdar23" / "ir_center.calibration.yaml"))
    invoke("-q", "run", str(tmp_path / "pipelines" / "openlabel.yaml"))
    report = make_report(tmp_path / "osdar23-run", labels, ReportConfig(truth_stream="ir_center"))
    acc = report.accuracy
    assert acc.truth_count == 2 and acc.recall == 1.0 and acc.precision == 1.0
    assert report.truth.distance_m[0] == pytest.approx(64.08, abs=0.01) and np.isnan(report.truth.distance_m[1])
    for name in ("homography", "multi_h", "fuzzyh"):
        assert acc.errors[name].n == 1 and acc.errors[name].bias_pct == pytest.approx(-3.8, abs=0.1), name
    assert acc.errors["pinhole"].n == 1 and abs(acc.errors["pinhole"].bias_pct) < 3
