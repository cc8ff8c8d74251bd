"""Rails to long range, end to end: issue 12's part-2 figures on the moving-train scenarios.

Per scenario, the frames are played in order through the region-growing finder, the motion
meter (the camera's pitch on the rails) and the hotspot detector hinted with those rails, as
the runner does, the finder and detector built fresh and given the scenario's calibration marks
(its mounting, as a user has it); each detection's foot
point is tested with ``Rails.contains`` (found or extrapolated track) and paired with the
true people (:mod:`fuzzyh_batch.rails.scoring`). Printed per scenario:

- ``on>600``: people standing on the track beyond 600 m, detected, that are ``on_track``
  (issue 12 wants >= 90 %), with how many person-frames were detected of those in view;
- ``beside>=4m``: people 4 m or more beside the track centre line, detected, that are
  (wrongly) ``on_track`` (wants <= 2 %);
- ``found>=800m``: frames whose found (not extrapolated) rails reach 800 m or farther and are
  right there (mean |u error| <= 1 px beyond 600 m) (wants >= 80 % on ``approach``), and the
  median reach;
- the mean |u error| of the found rails (all rows, and beyond 600 m) and of the extrapolated
  rows, and the finder's median milliseconds per frame (under whatever load the machine has).

Two sets: ``shipped`` (``approach``, ``approach-hilly``: the scenarios the finder was tuned
on) and ``held-out`` (footage not tuned on: other seeds, lenses, mounting heights, vibration,
day-lit polarity), reported separately.

    python benchmarks/eval_rails.py                       # both sets, every 2nd frame
    python benchmarks/eval_rails.py --set shipped --stride 1
    python benchmarks/eval_rails.py --only approach --duration 12

Last line: ``on_track_far=<a> beside=<b> found_800m_approach=<c>`` over the shipped set
(person-frames pooled over its scenarios; the reach share of ``approach`` alone).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

SHIPPED = {"approach": ("approach", {}), "approach-hilly": ("approach-hilly", {})}

# Not looked at while tuning: other seeds, a shorter and a longer lens, another mounting
# height, other vibration, rails warmer than the ballast (a sunlit day: polarity reversed).
HELD_OUT = {
    "approach-seed5-f3600": ("approach", {"seed": 5, "camera": {"fx": 3600, "height_m": 2.8, "pitch_deg": 1.3}}),
    "approach-seed8-f5000-vib": (
        "approach",
        {"seed": 8, "camera": {"fx": 5000, "height_m": 2.2, "pitch_deg": 1.4, "vibration": {"random_deg": 0.05, "sway_deg": 0.04, "sway_hz": 1.7}}},
    ),
    "approach-hilly-seed3-day": (
        "approach-hilly",
        {"seed": 3, "scene": {"temperatures_c": {"sky_zenith": -5, "sky_horizon": 8, "ground": 14, "ballast": 16, "sleepers": 15, "rails": 24, "atmosphere": 12}}},
    ),
    "approach-hilly-seed12-f4600": ("approach-hilly", {"seed": 12, "camera": {"fx": 4600, "height_m": 2.6}}),
}


def _both_rails_hidden() -> dict:
    """`approach` with its second person staying on the track: from 20 s on both people are
    within 800 m, each hiding the rail beside it, and no rail is in view to 800 m (this was
    `approach` until stop 25: its reach is bounded by the scene, not by the finder)."""
    from fuzzyh_batch.synth import load_scenario

    people = load_scenario("approach").model_dump()["people"]
    for person in people:
        if person["id"] == 2:
            person["trajectory"] = [{"t": 0.0, "distance_m": 1250.0, "lateral_m": -0.45}]
    return {"people": people}


HELD_OUT["approach-both-hidden"] = ("approach", _both_rails_hidden())
SETS = {"shipped": SHIPPED, "held-out": HELD_OUT}


def evaluate(label: str, base: str, changes: dict, stride: int, duration: float | None) -> dict:
    from fuzzyh_batch.motion import MotionParams, RailPitch
    from fuzzyh_batch.plugins import get_registry
    from fuzzyh_batch.rails.scoring import score_reach
    from fuzzyh_batch.synth import Renderer, load_scenario

    scenario = load_scenario(base).with_overrides(name=label, **changes)
    if duration is not None:
        scenario = scenario.with_overrides(duration_s=duration)
    renderer = Renderer(scenario)
    registry = get_registry()
    with tempfile.TemporaryDirectory() as tmp:
        marks = Path(tmp) / "marks.yaml"
        renderer.marks().save(marks)

        def build(kind, name, **params):
            spec = registry.get(kind, name)
            return spec.build(spec.params.model_validate(params))

        detector = build("detector", "hotspot", calibration=str(marks))
        finder = build("rails", "region-growing", calibration=str(marks))
        pitch = RailPitch.from_params(MotionParams(calibration=marks))  # as the runner builds it
        started = time.perf_counter()
        s = score_reach(
            renderer, finder, detector, range(0, renderer.frame_count, stride), clock=time.perf_counter, pitch=pitch
        )
    reach = np.asarray(s.found_reach_m)
    return {
        "label": label,
        "frames": s.frames,
        "rails_frames": s.rails_frames,
        "on_far": s.on_far,
        "on_far_hit": s.on_far_hit,
        "on_far_total": s.on_far_total,
        "beside": s.beside,
        "beside_hit": s.beside_hit,
        "found_800": s.reach_fraction(800.0),
        "reach_median": float(np.median(reach)) if len(reach) else float("nan"),
        "found_err": float(np.nanmean(s.found_error_px)) if s.found_error_px else float("nan"),
        "far_err": float(np.nanmean(s.far_error_px)) if np.isfinite(s.far_error_px).any() else float("nan"),
        "extrap_err": float(np.nanmean(s.extrapolated_error_px)) if s.extrapolated_error_px else float("nan"),
        "finder_ms": float(np.median(s.frame_ms[1:])) if len(s.frame_ms) > 1 else float("nan"),
        "seconds": time.perf_counter() - started,
    }


def pct(hit: int, of: int) -> str:
    return f"{100.0 * hit / of:5.1f} % ({hit}/{of})" if of else "   -  (0/0)"


def print_table(title: str, rows: list[dict]) -> None:
    print(f"\n{title}")
    print(f"{'scenario':28s} {'frames':>6s} {'on>600 on_track':>20s} {'detected':>9s} {'beside>=4m on_track':>20s} "
          f"{'found>=800m':>11s} {'reach':>6s} {'err px':>6s} {'>600m':>6s} {'extrap':>6s} {'ms':>5s}")
    for r in rows:
        if "error" in r:
            print(f"{r['label']:28s} failed: {r['error']}")
            continue
        det = f"{100.0 * r['on_far'] / max(r['on_far_total'], 1):.0f} %"
        print(
            f"{r['label']:28s} {r['frames']:6d} {pct(r['on_far_hit'], r['on_far']):>20s} {det:>9s} "
            f"{pct(r['beside_hit'], r['beside']):>20s} {100 * r['found_800']:10.1f}% {r['reach_median']:5.0f}m "
            f"{r['found_err']:6.2f} {r['far_err']:6.2f} {r['extrap_err']:6.2f} {r['finder_ms']:5.1f}"
        )
    ok = [r for r in rows if "error" not in r]
    hit, of = sum(r["on_far_hit"] for r in ok), sum(r["on_far"] for r in ok)
    bhit, bof = sum(r["beside_hit"] for r in ok), sum(r["beside"] for r in ok)
    print(f"{'all':28s} {sum(r['frames'] for r in ok):6d} {pct(hit, of):>20s} {'':9s} {pct(bhit, bof):>20s}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", choices=[*SETS, "all"], default="all")
    parser.add_argument("--only", nargs="*", help="scenario labels to run (of the chosen sets)")
    parser.add_argument("--stride", type=int, default=2, help="every n-th frame (the finder follows across the gap)")
    parser.add_argument("--duration", type=float, default=None, help="replace every scenario's duration, seconds")
    parser.add_argument("--workers", type=int, default=1, help="scenarios evaluated at once, in processes")
    args = parser.parse_args(argv)
    sets = list(SETS) if args.set == "all" else [args.set]
    jobs = [(s, label, base, changes) for s in sets for label, (base, changes) in SETS[s].items() if not args.only or label in args.only]
    results: dict[str, list[dict]] = {s: [] for s in sets}

    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            futures = [pool.submit(_run_job, job, args.stride, args.duration) for job in jobs]
            for f in futures:
                s, r = f.result()
                results[s].append(r)
    else:
        for job in jobs:
            s, r = _run_job(job, args.stride, args.duration)
            results[s].append(r)
    for s in sets:
        print_table(f"{s} (stride {args.stride})", results[s])
    shipped = [r for r in results.get("shipped", []) if "error" not in r]
    if shipped:
        hit, of = sum(r["on_far_hit"] for r in shipped), sum(r["on_far"] for r in shipped)
        bhit, bof = sum(r["beside_hit"] for r in shipped), sum(r["beside"] for r in shipped)
        reach = next((r["found_800"] for r in shipped if r["label"] == "approach"), float("nan"))
        print(f"on_track_far={hit / max(of, 1):.3f} beside={bhit / max(bof, 1):.3f} found_800m_approach={reach:.3f}")
    return 0


def _run_job(job, stride, duration):
    s, label, base, changes = job
    try:
        return s, evaluate(label, base, changes, stride, duration)
    except Exception as exc:  # one failing scenario is a row, not the end of the run
        return s, {"label": label, "error": f"{type(exc).__name__}: {exc}"}


if __name__ == "__main__":
    raise SystemExit(main())
