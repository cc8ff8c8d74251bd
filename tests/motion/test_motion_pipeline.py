"""The pipeline's motion section, the csv column and the runner measuring the pitch after any
rail finder."""

from __future__ import annotations

import csv
import json

import pytest
from calib_flat_track import FlatTrackCamera

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.errors import PipelineError
from fuzzyh_batch.pipeline import build_pipeline, load_pipeline
from fuzzyh_batch.runner import run_batch
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.writers.csv_writer import csv_columns

CAL = FlatTrackCamera(focal_px=4200.0, camera_height_m=2.4, pitch_deg=1.5)


@pytest.fixture
def cal(tmp_path):
    path = tmp_path / "cal.yaml"
    calibrate(CAL.marks(range(50, 1001, 50))).save(path)
    other = tmp_path / "other.yaml"
    calibrate(FlatTrackCamera(focal_px=4200.0, camera_height_m=3.0, pitch_deg=1.5).marks(range(50, 1001, 50))).save(other)
    return path, other


def pipeline(tmp_path, **parts):
    data = {"reader": {"use": "synthetic"}, "detector": {"use": "hotspot"}, **parts}
    return build_pipeline(data, source=str(tmp_path / "p.yaml"), base_dir=tmp_path)


def test_the_calibration_comes_from_the_rail_finder_else_a_compensating_estimator(tmp_path, cal):
    path, other = cal
    rails = {"use": "region-growing", "calibration": str(path)}
    assert pipeline(tmp_path, rails=rails).motion.calibration == path
    estimators = [
        {"use": "homography", "calibration": str(other), "compensate": "none"},
        {"use": "fuzzyh", "calibration": str(path)},
    ]
    assert pipeline(tmp_path, rails={"use": "hough"}, estimators=estimators).motion.calibration == path
    assert pipeline(tmp_path, rails=rails, motion={"calibration": "other.yaml"}).motion.calibration == other
    assert pipeline(tmp_path, rails=rails, motion={"pitch": "none"}).motion.calibration is None
    # the effective pipeline (manifest, --resume hash) carries the section
    assert pipeline(tmp_path, rails=rails, motion={"hold_frames": 2}).to_dict()["motion"]["hold_frames"] == 2


def test_a_bad_motion_section_is_a_one_line_error(tmp_path, cal):
    with pytest.raises(PipelineError) as info:
        pipeline(tmp_path, motion={"hold": 3})
    assert str(info.value).count("\n") == 0 and "motion" in str(info.value) and "'hold'" in str(info.value)
    assert "hold_frames" in str(info.value)  # the valid keys
    with pytest.raises(PipelineError, match="motion.*hold_frames"):
        pipeline(tmp_path, motion={"hold_frames": -1})
    with pytest.raises(PipelineError, match="key 'motion' must be a mapping"):
        pipeline(tmp_path, motion=5)


def test_set_reaches_the_motion_section(tmp_path, cal):
    path, _ = cal
    (tmp_path / "p.yaml").write_text(f"reader: synthetic\ndetector: hotspot\nrails: {{use: region-growing, calibration: {path}}}\n")
    p = load_pipeline(tmp_path / "p.yaml", overrides=["motion.hold_frames=1", "motion.min_gauge_px=20"])
    assert (p.motion.hold_frames, p.motion.min_gauge_px) == (1, 20.0)


@pytest.mark.e2e
def test_a_run_writes_each_frame_s_pitch_offset_and_counts_them(tmp_path):
    """The approach, one second of it: region-growing's rails, the pitch measured after them,
    the csv column right after on_track, the manifest's tally."""
    renderer = Renderer(load_scenario("approach"))
    calibration = tmp_path / "cal.yaml"
    calibrate(renderer.marks()).save(calibration)
    data = {
        "reader": {"use": "synthetic", "scenario": "approach", "duration_s": 0.6},
        "detector": {"use": "hotspot", "calibration": str(calibration)},
        "rails": {"use": "region-growing", "calibration": str(calibration)},
        "estimators": [{"use": "fuzzyh", "calibration": str(calibration)}, {"use": "fuzzyh", "name": "raw", "calibration": str(calibration), "compensate": "none"}],
        "output": str(tmp_path / "out"),
    }
    result = run_batch(build_pipeline(data, source="test", base_dir=tmp_path))
    assert result.exit_code == 0
    (entry,) = json.loads((tmp_path / "out" / "manifest.json").read_text())["recordings"]
    with open(tmp_path / "out" / "approach.csv", newline="") as f:
        header = next(csv.reader(f))
        f.seek(0)
        rows = list(csv.DictReader(f))
    assert header == csv_columns(["fuzzyh", "raw"]) and header[header.index("on_track") + 1] == "pitch_offset_px"
    assert sum(entry["pitch"].values()) == entry["frames_read"] == 15 and entry["pitch"].get("measured", 0) >= 13
    by_frame = {int(r["frame"]): r["pitch_offset_px"] for r in rows}
    known = {k: float(v) for k, v in by_frame.items() if v != ""}
    assert len(known) >= len(by_frame) - 2
    for frame, value in known.items():
        assert value == pytest.approx(renderer.pitch_offset_px(frame), abs=0.4)
