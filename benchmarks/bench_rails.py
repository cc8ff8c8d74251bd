"""Speed and accuracy of the rail finders on the synthetic scenarios (640x480 frames).

For each scenario, FRAMES consecutive frames are rendered first, then each finder (a fresh
instance per scenario, as the runner builds one per recording) runs over them in order.
Printed per finder and scenario: milliseconds per frame (median over the frames after the
first, i.e. while following the rails; the first frame, a cold start from seeds, apart),
frames with both rails found, mean |u error| on rows where the true gauge is >= 4 px, and
the fraction of those rows covered. The static finder is timed on the scenario's own marks.

Last line: ``region_growing_ms=<a> hough_ms=<b>``, the median milliseconds per frame over all
scenarios' tracked frames.

    /work/venv/bin/python benchmarks/bench_rails.py [--frames 120]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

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


def run(finder, frames, truths):
    times, found, errs, cover = [], 0, [], []
    for frame, truth in zip(frames, truths):
        t0 = time.perf_counter()
        rails = finder.find(frame)
        times.append((time.perf_counter() - t0) * 1e3)
        if rails is not None:
            found += 1
            e, c = errors(rails, truth)
            errs.append(e)
            cover.append(c)
    return times, found, errs, cover


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=120, help="consecutive frames per scenario")
    args = ap.parse_args()
    tracked = {"region-growing": [], "hough": [], "static": []}
    with tempfile.TemporaryDirectory() as tmp:
        for name in SCENARIOS:
            renderer = Renderer(load_scenario(name))
            n = min(args.frames, renderer.frame_count)
            frames = [renderer.frame(i) for i in range(n)]
            truths = [renderer.rails(i) for i in range(n)]
            marks = Path(tmp) / f"{name}-marks.yaml"
            renderer.marks().save(marks)
            finders = {
                "region-growing": build("region-growing"),
                "hough": build("hough"),
                "static": build("static", calibration=str(marks)),
            }
            for fname, finder in finders.items():
                times, found, errs, cover = run(finder, frames, truths)
                tracked[fname] += times[1:]
                print(
                    f"{fname:15s} {name:12s} {np.median(times[1:]):6.2f} ms/frame (first {times[0]:6.1f} ms)  "
                    f"found {found}/{n}  mean |u error| {np.mean(errs) if errs else float('nan'):.3f} px  "
                    f"rows covered {np.mean(cover) if cover else 0.0:.3f}"
                )
    print(f"region_growing_ms={np.median(tracked['region-growing']):.2f} hough_ms={np.median(tracked['hough']):.2f}")


if __name__ == "__main__":
    main()
