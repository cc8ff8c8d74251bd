"""Milliseconds per frame of the mcap and video writers (and rosbag2) at 640x480.

Frames come from the synthetic ``paper-site`` scenario (thermal-like 8-bit 640x480, people from
950 m in, rails), with boxes and two estimators' distances from its truth; they are rendered
before timing, so only the writers are measured (open + every write + close, divided by the
frame count). Each configuration is run once to warm up, then ``--repeat`` times, and the best
is kept.

    /work/venv/bin/python benchmarks/bench_writers.py [--frames 120] [--repeat 3]

Last line: ``mcap_ms=<default mcap writer> video_ms=<default video writer>``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from fuzzyh_batch.runner.outputs import AtomicOutputs
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.types import Detections, DistanceEstimates, FrameResult, RecordingInfo
from fuzzyh_batch.writers.mcap_writer import McapParams, McapWriter
from fuzzyh_batch.writers.rosbag2_writer import Rosbag2Params, Rosbag2Writer
from fuzzyh_batch.writers.video_writer import VideoParams, VideoWriter

ESTIMATORS = ["H400-950", "fuzzyh"]


def frame_results(frames: int) -> list[FrameResult]:
    r = Renderer(load_scenario("paper-site"))
    out = []
    for i in range(min(frames, r.frame_count)):
        frame = r.frame(i)
        truth = r.truth(i)
        dets = Detections([t.box for t in truth], [0.8] * len(truth), [t.label for t in truth], [t.object_id for t in truth])
        d = np.array([t.distance_m for t in truth])
        rails = r.rails(i)
        estimates = {
            "H400-950": DistanceEstimates("H400-950", d * 1.08),
            "fuzzyh": DistanceEstimates("fuzzyh", d * 1.02),
        }
        foot = dets.foot_points
        out.append(FrameResult(frame, dets, rails, estimates, rails.contains(foot[:, 0], foot[:, 1])))
    return out


def ms_per_frame(make_writer, results: list[FrameResult], repeat: int) -> tuple[float, int]:
    best, size = float("inf"), 0
    for attempt in range(repeat + 1):  # the first run warms caches and imports: not counted
        with tempfile.TemporaryDirectory() as tmp:
            outputs = AtomicOutputs(Path(tmp))
            writer = make_writer()
            start = time.perf_counter()
            writer.open(RecordingInfo("bench", None, "bench", ESTIMATORS), outputs)
            for result in results:
                writer.write(result)
            writer.close()
            elapsed = time.perf_counter() - start
            size = sum(f.stat().st_size for p in outputs.commit() for f in ([p] if p.is_file() else p.rglob("*")))
        if attempt:
            best = min(best, elapsed)
    return 1e3 * best / len(results), size // len(results)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    results = frame_results(args.frames)
    w, h = results[0].frame.width, results[0].frame.height
    print(f"{len(results)} frames {w}x{h}, {sum(len(r.detections) for r in results) / len(results):.1f} objects a frame")
    configs = {
        "mcap (default: jpeg q90, lz4)": lambda: McapWriter(McapParams()),
        "mcap raw mono8, lz4": lambda: McapWriter(McapParams(image_format="raw")),
        "mcap raw mono8, zstd": lambda: McapWriter(McapParams(image_format="raw", chunk_compression="zstd")),
        "mcap png level 1": lambda: McapWriter(McapParams(image_format="png")),
        "rosbag2 (default: jpeg q90)": lambda: Rosbag2Writer(Rosbag2Params()),
        "video (default: mp4v)": lambda: VideoWriter(VideoParams()),
    }
    figures = {}
    for name, make in configs.items():
        ms, size = ms_per_frame(make, results, args.repeat)
        figures[name] = ms
        print(f"{name:34s} {ms:7.2f} ms/frame  {size / 1024:8.1f} KiB/frame")
    print(f"mcap_ms={figures['mcap (default: jpeg q90, lz4)']:.2f} video_ms={figures['video (default: mp4v)']:.2f}")


if __name__ == "__main__":
    main()
