"""The runner end to end over real (small, lossless) videos made in the test."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from support_runs import PIPELINE, make_run
from support_video import TEST_PLUGIN_PATHS, box_at
from fuzzyh_batch.pipeline import load_pipeline
from fuzzyh_batch.runner import run_batch
from fuzzyh_batch.writers.csv_writer import csv_columns


def read_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.e2e
def test_csv_values_match_the_drawn_objects(tmp_path, test_plugins):
    pipeline = load_pipeline(make_run(tmp_path))
    result = run_batch(pipeline)
    assert result.exit_code == 0
    out = tmp_path / "out" / "a.csv"
    header = out.read_text().splitlines()[0].split(",")
    assert header == csv_columns(["f1000", "f2000"])
    rows = read_rows(out)
    assert [int(r["frame"]) for r in rows] == list(range(8))
    for row in rows:
        i = int(row["frame"])
        x1, y1, x2, y2 = box_at(i)
        assert (float(row["x1"]), float(row["y1"]), float(row["x2"]), float(row["y2"])) == (x1, y1, x2, y2)
        assert float(row["timestamp_s"]) == pytest.approx(i / 25.0, abs=1e-6)
        assert row["recording"] == "a" and row["object"] == "0" and row["label"] == "person"
        assert float(row["foot_u"]) == (x1 + x2) / 2 and float(row["foot_v"]) == y2
        assert row["on_track"] == ""  # no rail finder in this pipeline
        assert float(row["distance_f1000"]) == pytest.approx(1000 * 1.75 / (y2 - y1), abs=1e-3)
        assert float(row["distance_f2000"]) == pytest.approx(2000 * 1.8 / (y2 - y1), abs=1e-3)
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    (entry,) = manifest["recordings"]
    assert entry["status"] == "ok" and entry["frames_read"] == 8 and entry["detections"] == 8
    assert entry["pipeline_hash"] == pipeline.hash() and entry["version"]
    assert entry["outputs"] == [str(out)]
    # what the stages counted, by kind and pipeline name (the estimators count here)
    assert entry["counts"] == {"estimator": {"f1000": {"estimated": 8}, "f2000": {"estimated": 8}}}


@pytest.mark.e2e
def test_corrupt_recording_in_the_middle_fails_alone(tmp_path, test_plugins):
    path = make_run(tmp_path, names=("a.mkv", "c.mkv"), corrupt=("b.mkv",))
    result = run_batch(load_pipeline(path))
    assert result.exit_code == 1
    status = {e["recording"]: e for e in result.entries}
    assert [e["recording"] for e in result.entries] == ["a", "b", "c"]
    assert status["a"]["status"] == status["c"]["status"] == "ok"
    assert status["b"]["status"] == "failed"
    assert "reader (video)" in status["b"]["error"] and "b.mkv" in status["b"]["error"]
    assert len(read_rows(tmp_path / "out" / "a.csv")) == len(read_rows(tmp_path / "out" / "c.csv")) == 8
    assert not (tmp_path / "out" / "b.csv").exists()
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert {e["recording"]: e["status"] for e in manifest["recordings"]} == {"a": "ok", "b": "failed", "c": "ok"}


@pytest.mark.e2e
def test_stage_failure_mid_recording_names_the_stage_and_keeps_no_complete_file(tmp_path, test_plugins):
    text = PIPELINE.replace("{use: threshold, level: 128}", "{use: failing, fail_at: 3}")
    result = run_batch(load_pipeline(make_run(tmp_path, text=text)))
    (entry,) = result.entries
    assert entry["status"] == "failed"
    assert entry["error"] == "detector (failing): RuntimeError: detector broke on frame 3"
    assert entry["frames_read"] == 3
    assert entry["counts"]["detector"] == {"failing": {"frames_seen": 3}}  # counted up to the failure
    assert not (tmp_path / "out" / "a.csv").exists()
    # what was done is kept, under a name that does not look complete
    (leftover,) = entry["incomplete_outputs"]
    assert leftover.endswith("a.csv.partial") and len(read_rows(Path(leftover))) == 3


@pytest.mark.e2e
def test_parallel_jobs_give_the_same_csvs(tmp_path, test_plugins):
    path = make_run(tmp_path, names=("a.mkv", "b.mkv", "c.mkv"))
    serial = run_batch(load_pipeline(path, output=tmp_path / "serial"))
    parallel = run_batch(load_pipeline(path, output=tmp_path / "parallel"), jobs=2)
    assert serial.exit_code == parallel.exit_code == 0
    for name in ("a", "b", "c"):
        assert (tmp_path / "serial" / f"{name}.csv").read_bytes() == (tmp_path / "parallel" / f"{name}.csv").read_bytes()


@pytest.mark.e2e
def test_interrupted_run_leaves_nothing_complete_and_resume_matches(tmp_path, test_plugins):
    """Kill a real `fuzzyh-batch run` mid-way, then `--resume` it: the CSVs equal an
    uninterrupted run's."""
    path = make_run(tmp_path, names=("a.mkv", "b.mkv", "c.mkv"), frames=400)
    reference = run_batch(load_pipeline(path, output=tmp_path / "reference"))
    assert reference.exit_code == 0

    env = dict(os.environ, PYTHONPATH=os.pathsep.join(str(p) for p in TEST_PLUGIN_PATHS))
    cmd = [sys.executable, "-m", "fuzzyh_batch", "-q", "run", str(path), "--output", str(tmp_path / "out")]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out_dir = tmp_path / "out"
    deadline = time.time() + 30
    # wait until the first recording is finished and the second is being written, then kill
    while time.time() < deadline and not ((out_dir / "a.csv").exists() and (out_dir / "b.csv.partial").exists()):
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (out_dir / "a.csv").exists(), f"the run finished too fast or never started: {proc.stderr.read()!r}"
    assert not (out_dir / "c.csv").exists() and not (out_dir / "b.csv").exists()
    manifest = json.loads((out_dir / "manifest.json").read_text())
    assert [e["recording"] for e in manifest["recordings"] if e["status"] == "ok"] == ["a"]

    resumed = run_batch(load_pipeline(path, output=out_dir), resume=True)
    assert resumed.skipped_resume == ["a"]
    assert [e["recording"] for e in resumed.entries] == ["b", "c"]
    for name in ("a", "b", "c"):
        assert (out_dir / f"{name}.csv").read_bytes() == (tmp_path / "reference" / f"{name}.csv").read_bytes()
    assert not list(out_dir.glob("*.partial"))


def test_resume_reruns_when_the_pipeline_changed(tmp_path, test_plugins):
    path = make_run(tmp_path, frames=3)
    run_batch(load_pipeline(path))
    again = run_batch(load_pipeline(path, overrides=["f1000.focal_px=1500"]), resume=True)
    assert again.skipped_resume == [] and [e["recording"] for e in again.entries] == ["a"]
    same = run_batch(load_pipeline(path, overrides=["f1000.focal_px=1500"]), resume=True)
    assert same.skipped_resume == ["a"]


def test_stage_counts_leave_out_broken_counters():
    from types import SimpleNamespace

    from fuzzyh_batch.runner.recording import stage_counts

    class Counter:
        def __init__(self, got):
            self.got = got

        def counts(self):
            if isinstance(self.got, Exception):
                raise self.got
            return self.got

    cfg = lambda kind, name: SimpleNamespace(kind=kind, name=name)  # noqa: E731
    stages = [
        (cfg("estimator", "a"), Counter({"x": 2, "y": np.int64(3)})),
        (cfg("estimator", "b"), Counter(RuntimeError("broken"))),
        (cfg("detector", "d"), Counter(["not", "a", "mapping"])),
        (cfg("writer", "w"), Counter({"z": "many"})),
        (cfg("rails", "r"), object()),  # no counts() at all
    ]
    assert stage_counts(stages) == {"estimator": {"a": {"x": 2, "y": 3}}}
