"""Rendered frames per second of the scenario generator at 640x480.

Renders the first FRAMES frames of every shipped scenario (after the one-off setup, which is
timed separately) and prints one line per scenario (wall-clock rate, and CPU time a frame,
which a busy machine disturbs less), then ``synth_fps=<x>``: all frames over all rendering
wall-clock time.

    python benchmarks/bench_synth.py [FRAMES]
"""

from __future__ import annotations

import sys
import time

from fuzzyh_batch.synth import Renderer, load_scenario, shipped_scenarios


def main(frames: int = 300) -> None:
    total_frames, total_time = 0, 0.0
    for name in shipped_scenarios():
        scenario = load_scenario(name)
        started = time.perf_counter()
        renderer = Renderer(scenario)
        setup = time.perf_counter() - started
        n = min(frames, renderer.frame_count)
        started, cpu = time.perf_counter(), time.process_time()
        for i in range(n):
            renderer.frame(i)
        elapsed = time.perf_counter() - started
        cpu = time.process_time() - cpu
        total_frames += n
        total_time += elapsed
        w, h = renderer.image_size
        print(
            f"{name:14s} {w}x{h} {scenario.camera.bit_depth:2d}-bit  setup {setup * 1e3:5.0f} ms  "
            f"{n / elapsed:6.1f} frames/s  ({cpu / n * 1e3:.2f} ms CPU a frame, all threads)"
        )
    print(f"synth_fps={total_frames / total_time:.1f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 300)
