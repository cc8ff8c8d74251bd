"""The `boxes` detector: detections from a file (CSV, COCO, OpenLABEL), each frame given the
boxes of its file name, frame index or timestamp, and of its recording."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from support_openlabel import CameraStream, LabelledFrame, Thing, image_name, rotation_base, write_openlabel

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.cli.main import cli
from fuzzyh_batch.detectors.external import BoxesDetector, BoxesParams
from fuzzyh_batch.errors import PipelineError, StageError
from fuzzyh_batch.pipeline import load_pipeline
from fuzzyh_batch.readers.images import ImagesParams, ImagesReader
from fuzzyh_batch.report.build import make_report
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.synth.export import TruthCsv
from fuzzyh_batch.types import Frame

BLANK = np.zeros((480, 640), np.uint8)


def frame(index: int, recording: str = "trip", t_ns: int | None = None, name: str | None = None) -> Frame:
    return Frame(recording, index, index * 40_000_000 if t_ns is None else t_ns, BLANK, source_name=name)


def detector(path: Path, **params) -> BoxesDetector:
    return BoxesDetector(BoxesParams.model_validate({"path": str(path), **params}))


def write_csv(path: Path, header: list[str], rows: list[list]) -> Path:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    return path


@pytest.fixture(scope="module")
def level_site():
    return Renderer(load_scenario("paper-site").with_overrides(track={"profile": [{"from_m": 0, "grade_pct": 0}]}))


@pytest.fixture(scope="module")
def truth_csv(tmp_path_factory, level_site):
    """The generator's own truth.csv of paper-site's first frames (its truth sink, no pixels)."""
    path = tmp_path_factory.mktemp("truth") / "truth.csv"
    sink = TruthCsv(path, level_site)
    for i in range(4):
        sink.write(Frame(level_site.recording, i, level_site.timestamp_ns(i), BLANK))
    sink.close()
    return path


def test_truth_csv_gives_each_frame_its_true_boxes(truth_csv, level_site):
    """truth.csv qualifies as it is: its boxes by frame index, label person (it has none),
    the object column as the object id. Every row is taken: the generator writes only people
    at least partly in view, with the box it sees (clipped, or cut by a crest)."""
    boxes = detector(truth_csv)
    for i in (0, 3):
        dets = boxes.detect(frame(i, "paper-site"), None)
        truth = level_site.truth(i)
        assert len(dets) == len(truth) >= 5
        order = np.argsort(dets.track_id)
        np.testing.assert_allclose(dets.xyxy[order], [t.box for t in sorted(truth, key=lambda t: t.object_id)], atol=1e-4)
        assert dets.track_id[order].tolist() == sorted(t.object_id for t in truth)
        assert set(dets.label) == {"person"} and (dets.score == 1).all()
    assert len(boxes.detect(frame(99, "paper-site"), None)) == 0  # a frame the file does not list


def test_rows_are_matched_by_recording(tmp_path, truth_csv):
    header = ["recording", "frame", "timestamp_s", "object", "label", "score", "x1", "y1", "x2", "y2"]
    path = write_csv(tmp_path / "dets.csv", header, [
        ["a", 0, "0.000000000", 0, "person", 0.9, 10, 20, 14, 40],
        ["b", 0, "0.000000000", 0, "car", 0.5, 100, 200, 140, 230],
        ["b", 1, "0.040000000", 3, "person", 0.7, 1, 2, 3, 4],
    ])  # fmt: skip
    boxes = detector(path)
    a, b = boxes.detect(frame(0, "a"), None), boxes.detect(frame(0, "b"), None)
    assert a.xyxy.tolist() == [[10, 20, 14, 40]] and a.label.tolist() == ["person"] and a.score.tolist() == [0.9]
    assert b.label.tolist() == ["car"] and boxes.detect(frame(1, "b"), None).track_id.tolist() == [3]
    with pytest.raises(StageError, match=r"dets.csv: no boxes of recording 'c'; the file has recordings: a, b"):
        boxes.detect(frame(0, "c"), None)
    chosen = detector(path, recording="b", labels=["person"], rename={"person": "walker"})
    assert chosen.detect(frame(1, "c"), None).label.tolist() == ["walker"] and len(chosen.detect(frame(0, "c"), None)) == 0
    with pytest.raises(ValueError, match=r"labels \['Person'\]: no box of these labels; the file has: car, person"):
        detector(path, labels=["Person"])


def test_a_results_csv_by_timestamp(tmp_path):
    """A results CSV of this project (here ';'-separated) or any CSV with timestamp_s but no
    frame: each frame takes the boxes of the nearest time within tolerance_s."""
    header = ["recording", "timestamp_s", "object", "label", "score", "x1", "y1", "x2", "y2", "foot_u", "foot_v", "on_track", "distance_h"]
    path = tmp_path / "run.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f, delimiter=";")
        w.writerow(header)
        w.writerow(["trip", "1700000000.123456789", 0, "person", 0.8, 5, 6, 7, 9, 6, 9, 1, 512.5])
        w.writerow(["trip", "1700000000.163456789", 1, "person", 0.6, 15, 16, 17, 19, 16, 19, 0, ""])
    boxes = detector(path, tolerance_s=0.002)
    t0 = 1_700_000_000_123_456_789
    assert boxes.detect(frame(7, t_ns=t0 + 900_000), None).xyxy.tolist() == [[5, 6, 7, 9]]  # 0.9 ms off
    assert boxes.detect(frame(8, t_ns=t0 + 40_000_000), None).track_id.tolist() == [1]
    assert len(boxes.detect(frame(9, t_ns=t0 + 20_000_000), None)) == 0  # between the two, 20 ms from each
    with pytest.raises(StageError, match="match: frame: the file has no frame for its boxes"):
        detector(path, match="frame").detect(frame(0), None)


def test_coco_boxes_by_image_file_name_and_by_frame_number(tmp_path):
    """COCO: by file name for frames of image files (the images reader names its frames);
    by the frame number (frame_index, or the number a file name ends with) for a video's.
    COCO boxes are in pixel-corner coordinates: [x, y, w, h] covering columns 10..12 is
    x1 = 9.5, x2 = 12.5 here."""
    folder = tmp_path / "run1"
    folder.mkdir()
    for i in range(3):
        cv2.imwrite(str(folder / f"frame_{i:06d}.png"), BLANK)
    coco = {
        "images": [{"id": 7, "file_name": "images/frame_000002.png"}, {"id": 8, "file_name": "frame_000000.png"}],
        "annotations": [
            {"id": 1, "image_id": 7, "category_id": 1, "bbox": [10, 20, 3, 8], "score": 0.75, "track_id": 4},
            {"id": 2, "image_id": 8, "category_id": 2, "bbox": [50, 60, 4, 4]},
            {"id": 3, "image_id": 8, "category_id": 1, "bbox": [0, 0, 600, 400], "iscrowd": 1},
        ],
        "categories": [{"id": 1, "name": "person"}, {"id": 2, "name": "dog"}],
    }
    path = tmp_path / "coco.json"
    path.write_text(json.dumps(coco))
    boxes = detector(path)
    source = ImagesReader(ImagesParams(fps=25)).open(folder)
    found = {f.index: boxes.detect(f, None) for f in source}
    assert found[2].xyxy.tolist() == [[9.5, 19.5, 12.5, 27.5]] and found[2].score.tolist() == [0.75]
    assert found[2].label.tolist() == ["person"] and found[2].track_id.tolist() == [4]
    assert found[0].label.tolist() == ["dog"] and len(found[1]) == 0  # the crowd region is no object
    # frames of a video have no file name: the number in COCO's file name is the frame index
    assert detector(path).detect(frame(2), None).xyxy.tolist() == [[9.5, 19.5, 12.5, 27.5]]


def test_openlabel_boxes_of_a_stream_by_image_name_or_frame_id(tmp_path):
    cams = [CameraStream(name, (640, 480), 3535.0, (0.0, y, 3.5), rotation_base(2.2)) for name, y in (("ir_center", 0.0), ("ir_left", 0.4))]
    frames = [LabelledFrame(12 + i, f"1631441453.{i}00000000", [Thing("person0007", "person", (300.0 - i, 0.0, 0.875)),
                                                               Thing("car0001", "road_vehicle", (200.0, 6.0, 0.8), (4, 2, 1.6))])
              for i in range(2)]  # fmt: skip
    path = write_openlabel(tmp_path / "labels.json", cams, frames)
    boxes = detector(path, stream="ir_center", labels=["person"])
    by_name = boxes.detect(frame(0, name=image_name("ir_center", frames[1])), None)
    expected = cams[0].project([[299.0 + dx, dy, dz] for dx in (-0.25, 0.25) for dy in (-0.25, 0.25) for dz in (0, 1.75)])
    np.testing.assert_allclose(by_name.xyxy, [[*expected.min(axis=0), *expected.max(axis=0)]], atol=1e-9)
    assert by_name.label.tolist() == ["person"] and by_name.track_id.tolist() == [7]
    # frames without names (a video): OpenLABEL's frame numbers are the frame indices
    assert len(detector(path, stream="ir_center").detect(frame(13), None)) == 2
    assert len(detector(path, stream="ir_center").detect(frame(0), None)) == 0
    with pytest.raises(ValueError, match="stream: the file has 2 camera streams"):
        BoxesParams.model_validate({"path": str(path)})


def test_a_broken_file_is_reported_when_the_pipeline_is_validated(tmp_path):
    write_csv(tmp_path / "dets.csv", ["frame", "x1", "y1", "x2", "y2"], [[0, 1, 2, 3, 4], [1, "abc", 2, 3, 4]])
    write_csv(tmp_path / "swapped.csv", ["frame", "x1", "y1", "x2", "y2"], [[0, 5, 2, 3, 4]])
    write_csv(tmp_path / "noframe.csv", ["x1", "y1", "x2", "y2"], [[0, 5, 2, 3]])
    pipeline = tmp_path / "p.yaml"
    for name, message in [
        ("dets.csv", r"detector \(boxes\): .*dets.csv: line 3: column 'x1': 'abc' is not a number"),
        ("swapped.csv", r"swapped.csv: line 2: box \[5.0, 2.0, 3.0, 4.0\]: need x1 < x2 and y1 < y2"),
        ("noframe.csv", "noframe.csv: the header has neither 'frame' nor 'timestamp_s'"),
    ]:
        pipeline.write_text(f"inputs: [.]\nreader: {{use: images}}\ndetector: {{use: boxes, path: {name}}}\nestimators: []\n")
        with pytest.raises(PipelineError, match=message) as err:
            load_pipeline(pipeline)
        assert "\n" not in str(err.value)


def test_truth_boxes_score_the_estimators_without_detector_noise(tmp_path, truth_csv, level_site):
    """The use the detector is for: the generator's truth boxes as detections, a homography
    calibrated on the scenario's marks, and the report against the same truth.csv: every
    person found, the distance errors are the estimator's own (here: none, a flat track)."""
    run_dir = tmp_path / "frames" / "paper-site"
    run_dir.mkdir(parents=True)
    for i in range(4):
        cv2.imwrite(str(run_dir / f"{i:04d}.png"), BLANK)
    calibrate(level_site.marks()).save(tmp_path / "cal.yaml")
    pipeline = tmp_path / "p.yaml"
    pipeline.write_text(
        f"inputs: [frames/paper-site]\nreader: {{use: images, fps: 60}}\ndetector: {{use: boxes, path: {truth_csv}}}\n"
        "estimators: [{use: homography, calibration: cal.yaml}]\nwriters: [{use: csv}]\noutput: out\n"
    )
    result = CliRunner().invoke(cli, ["-q", "run", str(pipeline)])
    assert result.exit_code == 0, result.output
    acc = make_report(tmp_path / "out", truth_csv).accuracy
    assert acc.recall == 1.0 and acc.precision == 1.0
    assert acc.errors["homography"].n >= 20 and acc.errors["homography"].max_abs_pct < 0.05
