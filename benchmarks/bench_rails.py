"""Speed and accuracy of the rail finders on the synthetic scenarios (640x480 frames).

For each scenario, FRAMES consecutive frames are rendered first, then each finder (a fresh
instance per run, as the runner builds one per recording) runs over them in order, REPEATS
times; the run with the lowest median counts (the one least disturbed by other processes on
a shared machine). Printed per finder and scenario: wall-clock milliseconds per frame (median
over the frames after the first, i.e. while following the rails; the thread's CPU time beside
it; the first frame, a cold start from seeds, apart), frames with both rails found, mean
|u error| on rows where the true gauge is >= 4 px, and the fraction of those rows covered.
The static finder runs on the scenario's own marks.

Last line: ``region_growing_ms=<a> hough_ms=<b> pitch_ms=<c> region_growing_cpu_ms=<d>
pitch_cpu_ms=<e>``: the median wall-clock milliseconds per frame over all scenarios' followed
frames of the two finders, and of the camera-motion estimate (fuzzyh_batch.motion: the pitch
offset from the near rails, measured on region-growing's rails with the scenario's marks as
calibration; it runs after any finder); then the thread's CPU milliseconds of region-growing and
of the estimate (less disturbed than wall-clock on a loaded machine).

    /work/venv/bin/python benchmarks/bench_rails.py [--frames 120] [--repeats 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from fuzzyh_batch.motion import GaugeLaw, MotionParams, RailPitch
from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.synth import Renderer, load_scenario

SCENARIOS = ["paper-site", "curved", "hilly", "night-noisy"]


def build(name, **params):
    spec = get_registry().get("rails", name)
    return spec.build(spec.params.model_validate(params))


def errors(found, truth) -> tuple[float, float]:
    """(mean |u error| px, fraction of rows covered) over rows with true gauge >= 4 px."""
    v = np.arange(np.ceil(truth.top_row), np.floor(truth.bottom_row) + 1)
    tl, tr = truth.u_at(v)
    v = v[(tr - tl) >= 4.0]
    tl, tr = truth.u_at(v)
    gl, gr = found.u_at(v)
    err = np.abs(np.concatenate([gl - tl, gr - tr]))
    ok = np.isfinite(err)
    return (float(err[ok].mean()) if ok.any() else float("nan")), float(ok.mean())


def run(make_finder, frames, truths, repeats, pitch=None):
    """Per-frame wall-clock and CPU milliseconds of the repeat with the lowest median (the
    least disturbed by other processes), the accuracy of the first repeat, and with ``pitch``
    (a function making a fresh motion estimate) the milliseconds of the estimate on each
    frame's rails (wall-clock, CPU), of the fastest repeat."""
    best, pitch_best = None, None
    for r in range(repeats):
        finder = make_finder()
        meter = pitch() if pitch is not None else None
        times, cpu, found, errs, cover, pitch_times, pitch_cpu = [], [], 0, [], [], [], []
        for frame, truth in zip(frames, truths):
            t0, c0 = time.perf_counter(), time.thread_time()
            rails = finder.find(frame)
            times.append((time.perf_counter() - t0) * 1e3)
            cpu.append((time.thread_time() - c0) * 1e3)
            if meter is not None:
                t0, c0 = time.perf_counter(), time.thread_time()
                meter.frame(frame, rails)  # the near rails' centres measured on the image, the gauge law fitted
                pitch_times.append((time.perf_counter() - t0) * 1e3)
                pitch_cpu.append((time.thread_time() - c0) * 1e3)
            if r == 0 and rails is not None:
                found += 1
                e, c = errors(rails, truth)
                errs.append(e)
                cover.append(c)
        if r == 0:
            accuracy = (found, errs, cover)
        if best is None or np.median(times[1:]) < np.median(best[0][1:]):
            best = (times, cpu)
        if pitch_times and (pitch_best is None or np.median(pitch_times[1:]) < np.median(pitch_best[0][1:])):
            pitch_best = (pitch_times, pitch_cpu)
    return best[0], best[1], accuracy, pitch_best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=120, help="consecutive frames per scenario")
    ap.add_argument("--repeats", type=int, default=3, help="runs per finder and scenario; the fastest counts")
    args = ap.parse_args()
    tracked = {"region-growing": [], "hough": [], "static": []}
    tracked_cpu: list[float] = []
    pitch_times, pitch_cpu = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for name in SCENARIOS:
            renderer = Renderer(load_scenario(name))
            n = min(args.frames, renderer.frame_count)
            frames = [renderer.frame(i) for i in range(n)]
            truths = [renderer.rails(i) for i in range(n)]
            marks = Path(tmp) / f"{name}-marks.yaml"
            renderer.marks().save(marks)
            finders = {
                "region-growing": lambda: build("region-growing"),
                "hough": lambda: build("hough"),
                "static": lambda: build("static", calibration=str(marks)),
            }
            motion = MotionParams()
            law = GaugeLaw.from_marks(renderer.marks(), motion.min_gauge_px)
            for fname, make in finders.items():
                pitch = (lambda: RailPitch(law, motion)) if fname == "region-growing" else None
                times, cpu, (found, errs, cover), measured = run(make, frames, truths, args.repeats, pitch)
                tracked[fname] += times[1:]
                if measured is not None:
                    tracked_cpu += cpu[1:]
                    pitch_times += measured[0][1:]
                    pitch_cpu += measured[1][1:]
                print(
                    f"{fname:15s} {name:12s} {np.median(times[1:]):6.2f} ms/frame (cpu {np.median(cpu[1:]):5.2f}; "
                    f"first frame {times[0]:6.1f})  found {found}/{n}  "
                    f"mean |u error| {np.mean(errs) if errs else float('nan'):.3f} px  "
                    f"rows covered {np.mean(cover) if cover else 0.0:.3f}"
                )
    print(
        f"region_growing_ms={np.median(tracked['region-growing']):.2f} hough_ms={np.median(tracked['hough']):.2f} "
        f"pitch_ms={np.median(pitch_times):.3f} region_growing_cpu_ms={np.median(tracked_cpu):.2f} pitch_cpu_ms={np.median(pitch_cpu):.3f}"
    )


if __name__ == "__main__":
    main()
