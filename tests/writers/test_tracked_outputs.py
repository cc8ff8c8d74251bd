"""What the writers make of a pipeline with a tracker: track columns, smoothed distances,
tracks.csv, the MCAP /tracks channel."""

from __future__ import annotations

import csv
import json

import pytest
from mcap.reader import make_reader

from support_writer_results import ESTIMATORS, make_results, run_tracked_writer, run_writer

from fuzzyh_batch.writers.csv_writer import BASE_COLUMNS, CsvParams, CsvWriter, csv_columns, tracks_columns
from fuzzyh_batch.writers.mcap_writer import McapParams, McapWriter

N = 8  # frames: person A (moving 1 px and 1 m a frame away) and person B; frame 2 has no one


def rows_of(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_without_a_tracker_the_csv_is_as_before(tmp_path):
    (path,) = run_writer(CsvWriter(CsvParams()), make_results(N), tmp_path)
    header = path.read_text().splitlines()[0].split(",")
    assert header == [*BASE_COLUMNS, "distance_homography", "distance_fuzzyh"] == csv_columns(ESTIMATORS)
    assert not list(tmp_path.glob("*.tracks.csv"))


def test_with_a_tracker_rows_name_their_track_from_its_first_hit(tmp_path):
    paths = run_tracked_writer(CsvWriter(CsvParams()), make_results(N), tmp_path)
    assert sorted(p.name for p in paths) == ["rec01.csv", "rec01.tracks.csv"]
    rows = rows_of(tmp_path / "rec01.csv")
    header = list(rows[0])
    assert header == csv_columns(ESTIMATORS, tracked=True)
    assert header[3:5] == ["object", "track"] and header[-2:] == ["smoothed_homography", "smoothed_fuzzyh"]
    # `object` is the index in the frame; `track` the identity, also on the hits before the
    # track was confirmed (frames 0 and 1: confirmation came with the third hit, frame 3)
    a = [r for r in rows if r["object"] == "0"]
    assert [r["frame"] for r in a] == ["0", "1", "3", "4", "5", "6", "7"]
    assert {r["track"] for r in a} == {"1"} and {r["track"] for r in rows if r["object"] == "1"} == {"2"}
    for r in a:  # A's homography distance grows by 1 m a frame: a straight line, smoothed as it is
        assert float(r["smoothed_homography"]) == pytest.approx(float(r["distance_homography"]), abs=0.01)
    # fuzzyh gives no distance for B: no smoothed one either
    assert all(r["distance_fuzzyh"] == "" and r["smoothed_fuzzyh"] == "" for r in rows if r["track"] == "2")


def test_tracks_csv_has_one_row_per_track(tmp_path):
    run_tracked_writer(CsvWriter(CsvParams()), make_results(N), tmp_path)
    rows = rows_of(tmp_path / "rec01.tracks.csv")
    assert list(rows[0]) == tracks_columns(ESTIMATORS)
    a, b = rows
    assert (a["track"], a["label"], a["first_frame"], a["last_frame"], a["frames"]) == ("1", "person", "0", "7", "7")
    assert a["first_time_s"] == "1700000000.123456789"  # the recording's own clock, exact
    assert a["on_track_frames"] == "6"  # every frame with rails (frame 3 has none)
    assert float(a["first_homography"]) == pytest.approx(500.0, abs=0.01)
    assert float(a["min_homography"]) == pytest.approx(500.0, abs=0.01)
    # closing speed from the first estimator in pipeline order (homography): A moves away at
    # 1 m a frame, 60 m/s: not closing, so no time to reach
    assert float(a["closing_speed_mps"]) == pytest.approx(-60.0, abs=0.5) and a["time_to_reach_s"] == ""
    assert b["first_fuzzyh"] == b["min_fuzzyh"] == ""  # no fuzzyh distance for B at all
    assert float(b["first_homography"]) == pytest.approx(120.0)


def test_mcap_publishes_tracks_at_their_frames_times(tmp_path):
    results = make_results(N)
    path = next(p for p in run_tracked_writer(McapWriter(McapParams()), results, tmp_path) if p.suffix == ".mcap")
    times = {r.frame.index: r.frame.timestamp_ns for r in results}
    with open(path, "rb") as f:
        reader = make_reader(f)
        messages = [(ch.topic, m.log_time, json.loads(m.data)) for _, ch, m in reader.iter_messages(log_time_order=True) if ch.topic in ("/tracks", "/distances")]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    tracks = [(t, msg) for topic, t, msg in messages if topic == "/tracks"]
    assert len(tracks) == 14  # every hit of both tracks
    assert all(t == times[msg["frame"]] for t, msg in tracks)
    first = min((msg for _, msg in tracks if msg["track"] == 1), key=lambda m: m["frame"])
    assert first["frame"] == 0 and first["object"] == 0 and first["smoothed_m"]["homography"] == pytest.approx(500.0, abs=0.01)
    # the per-frame records carry the track as known when the frame was written
    distances = [msg for topic, _, msg in messages if topic == "/distances"]
    assert [m["track"] for m in distances if m["frame"] == 4] == [1, 2]
    assert [m["track"] for m in distances if m["frame"] == 0] == [None, None]
    assert json.loads(metadata["tracks"]["1"])["first_frame"] == 0


def test_viewer_labels_name_the_track(tmp_path):
    from fuzzyh_batch.writers import annotate

    results = make_results(N)
    run_tracked_writer(CsvWriter(CsvParams()), results, tmp_path)
    overlay = annotate.overlay_for(results[5], tracked=True)
    assert [b.lines[0].split()[1] for b in overlay.boxes] == ["T1", "T2"]
    overlay = annotate.overlay_for(results[0], tracked=True)  # not confirmed yet when frame 0 was drawn
    assert [b.lines[0].split()[1] for b in overlay.boxes] == ["#0", "#1"]
