"""A synthetic run with exact ground truth, written the way a real run writes it (the csv
writer's files and a manifest), for the report tests.

Three people per frame walk towards the camera from about 950 m to 100 m; their boxes shrink
with distance to a few pixels (so far ones need the foot-point match). Estimator ``exact`` is
the truth with 1 % noise, ``biased`` is exactly 5 % long. Every ``fp_every``-th frame has a
false detection; ``drop`` removes that fraction of the true detections (deterministically).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.runner.outputs import AtomicOutputs
from fuzzyh_batch.types import Detections, DistanceEstimates, Frame, FrameResult, RecordingInfo
from fuzzyh_batch.writers.csv_writer import CsvParams, CsvWriter

FOCAL_PX = 1600.0
PERSON_M = 1.8
FPS = 25.0
ESTIMATORS = ["exact", "biased"]
TRUTH_HEADER = ["recording", "frame", "timestamp_s", "object", "distance_m", "lateral_m", "x1", "y1", "x2", "y2", "foot_u", "foot_v"]


def true_objects(frame: int, frames: int):
    """(object id, distance m, lateral m, box) of the people in a frame."""
    out = []
    for k in range(3):
        d = 950.0 - k * 60.0 - (800.0 - k * 60.0) * frame / max(frames - 1, 1)
        lateral = -1.0 + k
        h = FOCAL_PX * PERSON_M / d
        w = 0.4 * h
        u = 320.0 + FOCAL_PX * lateral / d
        v = 200.0 + FOCAL_PX * 2.5 / d  # camera 2.5 m above the rails, horizon at row 200
        out.append((k + 1, d, lateral, (u - w / 2, v - h, u + w / 2, v)))
    return out


def make_run(
    out: Path, recordings=("trip-a", "trip-b"), frames: int = 40, drop: float = 0.0, fp_every: int = 10, seed: int = 1,
    tracked: bool = False,
) -> Path:
    """Write <out>/run (results CSVs + manifest.json) and <out>/truth.csv; returns the run folder.
    ``tracked``: a ``ground`` tracker (in pixels) runs as in a pipeline with ``tracker:``, so the
    CSVs have track ids and smoothed distances and a tracks.csv each."""
    rng = np.random.default_rng(seed)
    run_dir = out / "run"
    truth_rows = []
    entries = []
    for rec in recordings:
        outputs = AtomicOutputs(run_dir)
        writer = CsvWriter(CsvParams(decimals=3))
        info = RecordingInfo(rec, None, "synthetic", ESTIMATORS, "ground" if tracked else None)
        writer.open(info, outputs)
        tracker = None
        if tracked:
            spec = get_registry().get("tracker", "ground")
            tracker = spec.build(spec.params())
            tracker.open(info)
        for i in range(frames):
            ts_ns = int(round(i * 1e9 / FPS))
            boxes, dist, ids = [], [], []
            for obj, d, lateral, box in true_objects(i, frames):
                x1, y1, x2, y2 = box
                truth_rows.append([rec, i, f"{ts_ns / 1e9:.9f}", obj, f"{d:.3f}", f"{lateral:.3f}",
                                   *(f"{c:.3f}" for c in box), f"{(x1 + x2) / 2:.3f}", f"{y2:.3f}"])  # fmt: skip
                if rng.random() < drop:
                    continue
                jitter = rng.uniform(-0.8, 0.8, 4)
                boxes.append(np.array(box) + jitter)
                dist.append(d)
                ids.append(obj)
            if fp_every and i % fp_every == 0:
                boxes.append(np.array([50.0, 300.0, 70.0, 340.0]))  # a hot spot that is no person
                dist.append(60.0)
                ids.append(99)
            dist = np.array(dist)
            exact = dist * (1.0 + 0.01 * rng.standard_normal(len(dist)))
            biased = dist * 1.05
            dets = Detections(np.array(boxes).reshape(-1, 4), np.full(len(boxes), 0.8), ["person"] * len(boxes), ids)
            frame = Frame(rec, i, ts_ns, np.zeros((480, 640), np.uint8))
            estimates = {"exact": DistanceEstimates("exact", exact), "biased": DistanceEstimates("biased", biased)}
            result = FrameResult(frame, dets, None, estimates, None)
            if tracker is not None:
                dets.track_id = tracker.update(result)
            writer.write(result)
        if tracker is not None:
            writer.finish(tracker.finish())
        writer.close()
        entries.append({"recording": rec, "status": "ok", "outputs": [str(p) for p in outputs.commit()]})
    (run_dir / "manifest.json").write_text(json.dumps({"pipeline": "synthetic", "recordings": entries}))
    with open(out / "truth.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TRUTH_HEADER)
        w.writerows(truth_rows)
    return run_dir
