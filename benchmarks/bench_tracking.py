"""Speed of the ``ground`` tracker and of its offline smoothing.

Ten people at 400-1000 m (some walking, the camera approaching at 80 km/h) seen through the
paper-site calibration at 60 fps, foot points with a pixel of noise and a shared pitch jitter of
two pixels a frame, two estimators. ``tracker_ms`` is the cost of ``update`` a frame;
``smoother_ms`` is the cost of ``finish`` (smoothing every track's distances per estimator, the
whole run) divided by the frames. Other processes on a shared machine only ever add time, so
``update`` is timed in blocks of 50 frames and the fastest block counts (over ``--repeat``
runs), and ``finish`` by its fastest run. Also prints the memory the tracker keeps per hit.

    python benchmarks/bench_tracking.py [--frames 3000] [--objects 10]

Last line: ``tracker_ms=<a> smoother_ms=<b>``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.trackers.ground import GroundTracker
from fuzzyh_batch.trackers.params import GroundTrackerParams
from fuzzyh_batch.types import Detections, DistanceEstimates, Frame, FrameResult, RecordingInfo

FPS = 60.0
BLOCK = 50  # frames timed together
TRAIN_MPS = 80 / 3.6


def scene(frames: int, objects: int, seed: int = 0):
    """Per frame: (boxes (N, 4), true distances (N,)) of the people in view."""
    rng = np.random.default_rng(seed)
    renderer = Renderer(load_scenario("paper-site").with_overrides(duration_s=0.1))
    start = rng.uniform(350.0, 1000.0, objects)
    lateral = rng.uniform(-4.0, 4.0, objects)
    walk = rng.choice([0.0, 0.0, 1.3, -1.3], objects)
    out = []
    for i in range(frames):
        t = i / FPS
        # the train approaches; a person it has passed (under 350 m) is replaced by one at 1000 m
        d = 350.0 + np.mod(start - 350.0 - (TRAIN_MPS - walk) * t, 650.0)
        lat = lateral
        foot = renderer.project(np.stack([lat, d, np.zeros_like(d)], axis=1))
        foot = foot + rng.normal(0.0, 1.0, foot.shape)
        foot[:, 1] += rng.normal(0.0, 2.0)  # the whole image jumps with the camera's pitch
        h = 5000.0 * 1.75 / d
        w = 0.3 * h
        boxes = np.stack([foot[:, 0] - w / 2, foot[:, 1] - h, foot[:, 0] + w / 2, foot[:, 1]], axis=1)
        out.append((boxes, d))
    return renderer, out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=3000)
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--repeat", type=int, default=3, help="runs; the fastest counts (the machine is shared)")
    args = parser.parse_args(argv)
    renderer, frames = scene(args.frames, args.objects)
    image = np.zeros((4, 4), np.uint8)
    results = []
    for i, (boxes, d) in enumerate(frames):
        n = len(boxes)
        dets = Detections(boxes, np.full(n, 0.9), np.full(n, "person", dtype=object))
        noisy = d * (1 + 0.02 * np.random.default_rng(i).standard_normal(n))
        estimates = {"fuzzyh": DistanceEstimates("fuzzyh", noisy), "h400_950": DistanceEstimates("h400_950", noisy * 1.01)}
        results.append(FrameResult(Frame("bench", i, int(round(i * 1e9 / FPS)), image), dets, None, estimates, None))
    in_view = float(np.mean([len(b) for b, _ in frames]))
    with tempfile.TemporaryDirectory() as tmp:
        cal = Path(tmp) / "calibration.yaml"
        calibrate(renderer.marks()).save(cal)
        params = GroundTrackerParams(calibration=cal)
        best_update, best_finish = float("inf"), float("inf")
        for _ in range(args.repeat):
            tracker = GroundTracker(params)
            tracker.open(RecordingInfo("bench", None, "bench", ["fuzzyh", "h400_950"], "ground"))
            for start in range(0, len(results) - BLOCK + 1, BLOCK):
                t0 = time.perf_counter()
                for r in results[start : start + BLOCK]:
                    tracker.update(r)
                best_update = min(best_update, (time.perf_counter() - t0) / BLOCK)
            t1 = time.perf_counter()
            tracks = tracker.finish()
            best_finish = min(best_finish, time.perf_counter() - t1)
        hits = tracker._buffer.size
        print(f"{args.frames} frames, {in_view:.1f} objects a frame in view on average, {len(tracks)} confirmed tracks, {hits} hits")
        print(
            f"memory kept per hit: {tracker._buffer.bytes_per_row} bytes ({tracker._buffer.nbytes / max(hits, 1):.0f} with the "
            "buffer's spare capacity); an hour at 60 fps with 10 objects in view: "
            f"{tracker._buffer.bytes_per_row * 60 * 3600 * 10 / 2**20:.0f} MiB"
        )
    print(f"tracker_ms={1000 * best_update:.3f} smoother_ms={1000 * best_finish / args.frames:.3f}")


if __name__ == "__main__":
    main()
