"""Runner overhead: frames per second of a pipeline with trivial stages against a bare OpenCV
read loop over the same 640x480 video. Last line: runner_fps=<x> bare_fps=<y> ratio=<x/y>.

    python benchmarks/bench_runner.py [--frames 600] [--repeat 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from fuzzyh_batch import hookimpl
from fuzzyh_batch.pipeline import build_pipeline
from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.types import Detections, DistanceEstimates


class OneBox:
    """A detector that costs nothing: one fixed box per frame."""

    def __init__(self, params):
        self.dets = Detections([[300, 200, 310, 230]], [0.9], ["person"])

    def detect(self, frame, rails_hint):
        return self.dets


class Constant:
    def __init__(self, params):
        pass

    def estimate(self, frame, detections, rails):
        return DistanceEstimates("c", np.full(len(detections), 500.0))


class Discard:
    def __init__(self, params):
        pass

    def open(self, recording, outputs):
        pass

    def write(self, result):
        pass

    def close(self):
        pass


class TrivialStages:
    @hookimpl
    def register_detectors(self, register):
        register("one-box", OneBox, description="one fixed box")

    @hookimpl
    def register_estimators(self, register):
        register("constant", Constant, description="500 m")

    @hookimpl
    def register_writers(self, register):
        register("discard", Discard, description="writes nothing")


def make_video(path: Path, frames: int) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 60, (640, 480), isColor=False)
    rng = np.random.default_rng(0)
    base = rng.integers(0, 60, (480, 640), dtype=np.uint8)
    for i in range(frames):
        image = base.copy()
        cv2.rectangle(image, (300 + i % 50, 200), (310 + i % 50, 230), 255, -1)
        writer.write(image)
    writer.release()


def bare_loop(path: Path) -> float:
    cap = cv2.VideoCapture(str(path))
    n, start = 0, time.perf_counter()
    while True:
        ok, image = cap.read()
        if not ok:
            break
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)  # the same work the reader does for grey video
        n += 1
    elapsed = time.perf_counter() - start
    cap.release()
    return n / elapsed


def runner_loop(path: Path, out: Path, registry) -> float:
    from fuzzyh_batch.runner import run_batch

    data = {
        "inputs": [str(path)],
        "reader": {"use": "video"},
        "detector": {"use": "one-box"},
        "estimators": [{"use": "constant", "name": "a"}, {"use": "constant", "name": "b"}],
        "writers": [{"use": "discard"}],
        "output": str(out),
    }
    pipeline = build_pipeline(data, source="bench", base_dir=out, registry=registry)
    start = time.perf_counter()
    result = run_batch(pipeline)
    elapsed = time.perf_counter() - start
    return result.entries[0]["frames_read"] / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=600)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    registry = get_registry(extra_plugins=[TrivialStages()])
    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / "bench.mp4"
        make_video(video, args.frames)
        bare, runner = [], []
        for i in range(args.repeat):  # interleaved, so that machine load hits both alike
            bare.append(bare_loop(video))
            runner.append(runner_loop(video, Path(tmp) / f"out{i}", registry))
        print(f"frames={args.frames} bare_fps_runs={[round(b) for b in bare]} runner_fps_runs={[round(r) for r in runner]}")
        b, r = max(bare), max(runner)
        print(f"runner_fps={r:.1f} bare_fps={b:.1f} ratio={r / b:.3f}")


if __name__ == "__main__":
    main()
