"""A small run with a real recording, for the review page tests: a lossless video of two warm
figures and the run's own csv and mcap writers' files over it, with a manifest as the runner
writes it (the reader to read the video again, the recording's path and outputs).

Person 1 walks towards the camera from 600 m to 500 m (its box grows from 6 px), on the
track; person 2 stands beside the track at 800 m, seen from frame 4 to 21 only. Estimator
``near`` is exact, ``far`` is 2 % long except at frame ``SPIKE_FRAME``, where it reads 30 %
long for person 1 (the largest disagreement). With ``tracked``, the writers are told the
pipeline has a tracker and get its tracks at the end, as the runner gives them: person 1 is
track 7, person 2 track 9, one stray detection stays unconfirmed; the smoothed distances are
the true ones (``far`` 2 % long, without the spike), so the csv writer adds the ``track`` and
``smoothed_<name>`` columns and writes ``<recording>.tracks.csv``.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from fuzzyh_batch.runner.outputs import AtomicOutputs
from fuzzyh_batch.types import Detections, DistanceEstimates, Frame, FrameResult, Rails, RecordingInfo, Track, Tracks
from fuzzyh_batch.writers.csv_writer import CsvParams, CsvWriter
from fuzzyh_batch.writers.mcap_writer import McapParams, McapWriter

FPS = 10.0
FRAMES = 24
SIZE = (200, 150)  # width, height
SPIKE_FRAME = 15
ESTIMATORS = ["near", "far"]
RECORDING = "trip"
TRACK_IDS = {1: 7, 2: 9}
RAILS = Rails(np.array([[96.0, 40.0], [60.0, 149.0]]), np.array([[104.0, 40.0], [140.0, 149.0]]))


def person(obj: int, i: int) -> tuple[float, float, tuple[int, int, int, int]] | None:
    """(distance m, box height px, integer box x1, y1, x2, y2 with exclusive x2, y2) of a
    person in frame i, or None when it is not in the frame."""
    if obj == 1:
        d = 600.0 - 100.0 * i / (FRAMES - 1)
        h = int(round(6 * 600.0 / d))
        x1, y2 = 98, 60 + i
        return d, h, (x1, y2 - h, x1 + 3, y2)
    if 4 <= i <= 21:
        return 800.0, 6, (150, 44, 153, 50)
    return None


def write_video(path: Path) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), FPS, SIZE, isColor=False)
    assert writer.isOpened(), f"cannot write {path}"
    for i in range(FRAMES):
        image = np.full((SIZE[1], SIZE[0]), 60, np.uint8)
        for obj in (1, 2):
            p = person(obj, i)
            if p is not None:
                x1, y1, x2, y2 = p[2]
                image[y1:y2, x1:x2] = 250
        writer.write(image)
    writer.release()
    return path


def frame_results(video: Path, label: str = "person", tracked: bool = False) -> list[FrameResult]:
    cap = cv2.VideoCapture(str(video))
    results = []
    for i in range(FRAMES):
        ok, image = cap.read()
        assert ok
        boxes, dists, ids, on = [], [], [], []
        for obj in (1, 2):
            p = person(obj, i)
            if p is not None:
                d, _, box = p
                boxes.append(box)
                dists.append(d)
                ids.append(obj)
                on.append(obj == 1)
        if i == 11:  # a stray hot spot for one frame
            boxes.append((20, 120, 24, 126))
            dists.append(90.0)
            ids.append(3)
            on.append(False)
        near = np.array(dists)
        far = near * np.where((np.array(ids) == 1) & (i == SPIKE_FRAME), 1.30, 1.02)
        track_ids = [TRACK_IDS.get(o, -1) for o in ids] if tracked else ids
        dets = Detections(np.array(boxes, float), np.full(len(boxes), 0.9), [label] * len(boxes), track_ids)
        frame = Frame(RECORDING, i, int(round(i * 1e9 / FPS)), image[:, :, 0].copy())
        estimates = {"near": DistanceEstimates("near", near), "far": DistanceEstimates("far", far)}
        results.append(FrameResult(frame, dets, RAILS, estimates, np.array(on, bool)))
    cap.release()
    return results


def tracks_of(results: list[FrameResult]) -> Tracks:
    """The confirmed tracks of the scene, as a tracker gives them at the end of the recording."""
    tracks = []
    for obj, tid in TRACK_IDS.items():
        hits = [(r, i) for r in results for i, t in enumerate(r.detections.track_id.tolist()) if t == tid]
        frame = np.array([r.frame.index for r, _ in hits])
        true = np.array([person(obj, r.frame.index)[0] for r, _ in hits])
        t_s = np.array([r.frame.timestamp_ns for r, _ in hits]) * 1e-9
        rate = np.gradient(true, t_s)
        tracks.append(Track(
            tid, "person", frame, np.array([r.frame.timestamp_ns for r, _ in hits]), np.array([i for _, i in hits]),
            np.array([int(r.on_track[i]) for r, i in hits], np.int8),
            distance={e: np.array([r.estimates[e].metres[i] for r, i in hits]) for e in ESTIMATORS},
            smoothed={"near": true, "far": true * 1.02}, rate_mps={"near": rate, "far": rate * 1.02},
            rate_std_mps={"near": 0.5, "far": 0.5},
        ))  # fmt: skip
    return Tracks(tracks, ESTIMATORS, closing_from="near")


def make_review_run(out: Path, tracked: bool = False, label: str = "person") -> Path:
    """Write <out>/trip.mkv and the run folder <out>/run; returns the run folder."""
    out.mkdir(parents=True, exist_ok=True)
    video = write_video(out / f"{RECORDING}.mkv")
    run_dir = out / "run"
    outputs = AtomicOutputs(run_dir)
    writers = [CsvWriter(CsvParams()), McapWriter(McapParams())]
    info = RecordingInfo(RECORDING, video, "review-test", ESTIMATORS, "ground" if tracked else None)
    for w in writers:
        w.open(info, outputs)
    results = frame_results(video, label, tracked)
    for result in results:
        for w in writers:
            w.write(result)
    if tracked:
        tracks = tracks_of(results)
        for w in writers:
            w.finish(tracks)
    for w in writers:
        w.close()
    files = outputs.commit()
    manifest = {
        "pipeline": "review-test",
        "pipeline_file": str(out / "review-test.yaml"),
        "pipeline_hash": "0123456789abcdef",
        "effective_pipeline": {"name": "review-test", "reader": {"use": "video"}, "rails": None},
        "version": "test",
        "started": "2026-01-01T00:00:00+0000",
        "finished": "2026-01-01T00:00:05+0000",
        "recordings": [
            {"recording": RECORDING, "path": str(video), "status": "ok", "frames_read": FRAMES, "frames_skipped": 2,
             "skipped_reasons": {"unreadable": 2}, "detections": 0, "partial_reason": None, "error": None,
             "outputs": [str(p) for p in files], "seconds": 1.5},
            {"recording": "broken", "path": str(out / "broken.mkv"), "status": "failed", "frames_read": 0,
             "frames_skipped": 0, "skipped_reasons": {}, "detections": 0, "partial_reason": None,
             "error": "reader (video): cannot open broken.mkv", "outputs": []},
        ],
    }  # fmt: skip
    (run_dir / "manifest.json").write_text(json.dumps(manifest, indent=2))
    return run_dir
