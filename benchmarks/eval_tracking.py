"""Tracking and smoothing accuracy end to end on synthetic scenarios (not a speed benchmark).

For each scenario: render it, calibrate from its rail marks, run hot-spot + region-growing +
homography/FuzzyH + the ``ground`` tracker + csv, and score the run against the exact truth with
the report's tracking metrics (IDF1, identity switches per 1000 true object-frames, MOTA) and its
raw-versus-smoothed table (FuzzyH median error, smoothed over raw).

    python benchmarks/eval_tracking.py                      # the tuning set (shipped scenarios + a vibrating one)
    python benchmarks/eval_tracking.py --set held-out       # footage not tuned on: other seeds, lenses, vibration
    python benchmarks/eval_tracking.py --only paper-site --duration 3
    python benchmarks/eval_tracking.py --set all --work runs/ --retrack   # only the tracker again

``--retrack`` reuses the runs already in ``--work`` (detections, rails and distances do not
depend on the tracker): it feeds their CSVs' rows to a fresh tracker and the csv writer, as the
runner does, and scores that; a quick way to try tracker parameters.

The last line is ``worst_idf1=<a> worst_switches_per_1000=<b> worst_vibration_ratio=<c>
worst_static_ratio=<d>`` over the scenarios run (ratio = smoothed / raw FuzzyH median error;
"vibration" for the scenarios whose camera vibrates, "static" for the others).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import yaml

# the tuning set: every shipped scenario with people (the approach ones of a moving train too),
# and paper-site with a train-like mount's pitch jitter (a few hundredths of a degree) and a sway
VIBRATION = {"amplitude_deg": 0.02, "frequency_hz": 1.3, "random_deg": 0.03}
TUNING = {
    "paper-site": ("paper-site", {}),
    "angled-camera": ("angled-camera", {}),
    "curved": ("curved", {}),
    "hilly": ("hilly", {}),
    "night-noisy": ("night-noisy", {}),
    "paper-site-vibration": ("paper-site", {"camera": {"vibration": VIBRATION}}),
    # a moving train (issue 12's scenarios): 80 km/h, 1100 m to 300 m, 0.04 deg jitter and sway
    "approach": ("approach", {}),
    "approach-hilly": ("approach-hilly", {}),
}
# footage not tuned on: other seeds, the f 4200 px / 2.4 m lens of a train camera, stronger and
# other vibration
HELD_OUT = {
    "paper-site-f4200-vib": ("paper-site", {"seed": 17, "camera": {"fx": 4200, "height_m": 2.4, "pitch_deg": 1.6, "vibration": {"amplitude_deg": 0.01, "frequency_hz": 0.8, "random_deg": 0.04}}}),
    "hilly-vib-seed11": ("hilly", {"seed": 11, "camera": {"vibration": {"amplitude_deg": 0.015, "frequency_hz": 2.1, "random_deg": 0.03}}}),
    "curved-vib-seed13": ("curved", {"seed": 13, "camera": {"vibration": {"amplitude_deg": 0.0, "frequency_hz": 1.0, "random_deg": 0.03}}}),
    "night-noisy-seed9": ("night-noisy", {"seed": 9}),
    "angled-camera-seed21": ("angled-camera", {"seed": 21}),
    "paper-site-seed5": ("paper-site", {"seed": 5}),
    # people crossing the track in front of others (whole bodies hidden for a moment), vibrating
    "crossing-vib": ("paper-site", {"seed": 23, "camera": {"vibration": {"amplitude_deg": 0.01, "frequency_hz": 1.1, "random_deg": 0.025}}, "people": [
        {"id": 1, "trajectory": [{"t": 0, "distance_m": 650, "lateral_m": 0.0}]},
        {"id": 2, "height_m": 1.8, "width_m": 0.52, "trajectory": [{"t": 0, "distance_m": 600, "lateral_m": -6.0}, {"t": 8.5, "distance_m": 600, "lateral_m": 6.0}]},
        {"id": 3, "height_m": 1.7, "width_m": 0.48, "trajectory": [{"t": 0, "distance_m": 820, "lateral_m": 0.8}]},
        {"id": 4, "trajectory": [{"t": 0, "distance_m": 780, "lateral_m": 5.0}, {"t": 10, "distance_m": 780, "lateral_m": -4.0}]},
        {"id": 5, "height_m": 1.65, "width_m": 0.46, "trajectory": [{"t": 0, "distance_m": 450, "lateral_m": 1.6}, {"t": 10, "distance_m": 470, "lateral_m": 1.6}]},
    ]}),
}
SETS = {"tuning": TUNING, "held-out": HELD_OUT}


def pipeline_text(scenario_file: Path, calibration: Path, tracker: dict | None, compensate: str = "rails") -> str:
    cal = str(calibration)
    doc = {
        "name": "eval-tracking",
        "reader": {"use": "synthetic", "scenario": str(scenario_file)},
        "detector": {"use": "hotspot", "calibration": cal},
        "rails": {"use": "region-growing", "calibration": cal},
        "estimators": [
            {"use": "fuzzyh", "calibration": cal, "compensate": compensate},
            {"use": "homography", "name": "h400_950", "calibration": cal, "compensate": compensate},
        ],
        "tracker": {"use": "ground", "calibration": cal, **(tracker or {})},
        "writers": [{"use": "csv"}],
        "output": "run",
    }
    return yaml.safe_dump(doc, sort_keys=False)


def retrack(folder: Path, label: str, tracker: dict | None, compensate: str = "rails") -> None:
    """Run the tracker again over the detections of ``folder/run/<label>.csv`` (from an earlier
    run) and write the CSV anew through the csv writer, as the runner would."""
    import csv as csvlib

    import numpy as np

    from fuzzyh_batch.pipeline import load_pipeline
    from fuzzyh_batch.runner.outputs import AtomicOutputs
    from fuzzyh_batch.types import Detections, DistanceEstimates, Frame, FrameResult, RecordingInfo

    pipeline_file = folder / "pipeline.yaml"
    pipeline_file.write_text(pipeline_text(folder / f"{label}.yaml", folder / "calibration.yaml", tracker, compensate))
    pipeline = load_pipeline(pipeline_file, check_files=False)
    with open(folder / "run" / f"{label}.csv", newline="") as f:
        rows = list(csvlib.DictReader(f))
    names = pipeline.estimator_names
    info = RecordingInfo(label, None, pipeline.name, names, pipeline.tracker.name)
    tracker_stage = pipeline.tracker.build()
    tracker_stage.open(info)
    outputs = AtomicOutputs(folder / "run")
    writer = pipeline.writers[0].build()
    writer.open(info, outputs)
    by_frame: dict[int, list] = {}
    times: dict[int, int] = {}
    for r in rows:
        by_frame.setdefault(int(r["frame"]), []).append(r)
        times[int(r["frame"])] = int(round(float(r["timestamp_s"]) * 1e9))
    image = np.zeros((2, 2), np.uint8)
    for index in sorted(by_frame):
        group = sorted(by_frame[index], key=lambda r: int(r["object"]))
        dets = Detections([[float(r[k]) for k in ("x1", "y1", "x2", "y2")] for r in group], [float(r["score"]) for r in group], [r["label"] for r in group])
        estimates = {n: DistanceEstimates(n, [float(r[f"distance_{n}"] or "nan") for r in group]) for n in names}
        on_track = None if group[0]["on_track"] == "" else np.array([r["on_track"] == "1" for r in group])
        result = FrameResult(Frame(label, index, times[index], image), dets, None, estimates, on_track)
        dets.track_id = tracker_stage.update(result)
        writer.write(result)
    writer.finish(tracker_stage.finish())
    writer.close()
    outputs.commit()
    # the manifest is the first run's (and may name its files elsewhere): the folder is what counts
    (folder / "run" / "manifest.json").unlink(missing_ok=True)


def evaluate(
    label: str, base: str, changes: dict, duration: float | None, work: Path, tracker: dict | None, again: bool = False, compensate: str = "rails"
) -> dict:
    from fuzzyh_batch.calibration import calibrate
    from fuzzyh_batch.pipeline import load_pipeline
    from fuzzyh_batch.report.build import make_report
    from fuzzyh_batch.runner import run_batch
    from fuzzyh_batch.synth import Renderer, load_scenario

    folder = work / label
    folder.mkdir(parents=True, exist_ok=True)
    if again:
        retrack(folder, label, tracker, compensate)
        return score(folder, label, load_scenario(folder / f"{label}.yaml"), None)
    scenario = load_scenario(base).with_overrides(name=label, **changes)
    if duration is not None:
        scenario = scenario.with_overrides(duration_s=duration)
    scenario_file = folder / f"{label}.yaml"
    scenario_file.write_text(yaml.safe_dump(scenario.model_dump(mode="json"), sort_keys=False))
    renderer = Renderer(scenario)
    calibration = folder / "calibration.yaml"
    cal = calibrate(renderer.marks())
    if not cal.range_matrices():  # a track shorter than the paper's ranges: a matrix per 50 m of marks
        cal = calibrate(renderer.marks(), consecutive=True)
    cal.save(calibration)
    truth = folder / "truth.csv"
    with open(truth, "w") as f:
        f.write("recording,frame,timestamp_s,object,distance_m,lateral_m,x1,y1,x2,y2,foot_u,foot_v\n")
        for i in range(renderer.frame_count):
            for obj in renderer.truth(i):
                f.write(",".join(str(v) for v in (label, i, renderer.timestamp_ns(i) / 1e9, obj.object_id, obj.distance_m, obj.lateral_m, *obj.box, *obj.foot)) + "\n")
    pipeline_file = folder / "pipeline.yaml"
    pipeline_file.write_text(pipeline_text(scenario_file, calibration, tracker, compensate))
    batch = run_batch(load_pipeline(pipeline_file), quiet=True)
    entry = batch.entries[0]
    if entry["status"] != "ok":
        return {"label": label, "error": entry.get("error")}
    return score(folder, label, scenario, entry["frames_read"])


def score(folder: Path, label: str, scenario, frames: int | None) -> dict:
    from fuzzyh_batch.report.build import make_report

    report = make_report(folder / "run", folder / "truth.csv")
    overall = report.tracking.overall
    smoothing = {row.estimator: row for row in report.tracking.smoothing if row.recording == "all"}
    fz = smoothing.get("fuzzyh")
    return {
        "label": label,
        "vibration": scenario.camera.vibration.active,
        "frames": frames if frames is not None else len({int(f) for f in report.run.detections.frame}),
        "truth_rows": overall.truth_rows,
        "excluded": overall.excluded_objects,
        "hidden_rows": overall.hidden_rows,
        "tracks": overall.tracks,
        "objects": overall.unique_objects,
        "idf1": overall.idf1,
        "mota": overall.mota,
        "switches": overall.switches,
        "per_1000": overall.switches_per_1000,
        "recall": report.accuracy.recall,
        "raw_median": fz.raw_median_pct if fz else float("nan"),
        "smoothed_median": fz.smoothed_median_pct if fz else float("nan"),
        "ratio": fz.ratio if fz else float("nan"),
        "raw_p95": fz.raw_p95_pct if fz else float("nan"),
        "smoothed_p95": fz.smoothed_p95_pct if fz else float("nan"),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", choices=[*SETS, "all"], default="tuning")
    parser.add_argument("--only", nargs="*", help="scenario labels to run (of the chosen set)")
    parser.add_argument("--duration", type=float, default=None, help="replace every scenario's duration, seconds")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--work", type=Path, default=None, help="folder for the runs (default: a temporary one)")
    parser.add_argument("--tracker", default="{}", help="tracker parameters as YAML, e.g. '{gate: 20}'")
    parser.add_argument("--retrack", action="store_true", help="only run the tracker again over the runs in --work")
    parser.add_argument(
        "--compensate", choices=("rails", "none"), default="rails", help="the estimators' pitch compensation (none: the raw errors of a vibrating camera)"
    )
    args = parser.parse_args(argv)
    chosen = {**TUNING, **HELD_OUT} if args.set == "all" else SETS[args.set]
    if args.only:
        chosen = {k: v for k, v in chosen.items() if k in args.only}
    tracker = yaml.safe_load(args.tracker) or {}
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            futures = [
                pool.submit(evaluate, label, base, changes, args.duration, work, tracker, args.retrack, args.compensate)
                for label, (base, changes) in chosen.items()
            ]
            results = []
            for label, future in zip(chosen, futures):
                try:
                    results.append(future.result())
                except Exception as exc:  # one scenario's failure is its row, not the end of the table
                    results.append({"label": label, "error": f"{type(exc).__name__}: {exc}"})
    header = f"{'scenario':24} {'frames':>6} {'truth':>6} {'hidden':>6} {'objs':>4} {'tracks':>6} {'recall':>6} {'IDF1':>6} {'MOTA':>6} {'IDSW':>4} {'/1000':>6} {'raw med %':>9} {'smooth %':>8} {'ratio':>6} {'raw p95':>7} {'sm p95':>7}  excluded"
    print(header)
    for r in results:
        if "error" in r:
            print(f"{r['label']:24} FAILED: {r['error']}")
            continue
        print(
            f"{r['label']:24} {r['frames']:6d} {r['truth_rows']:6d} {r['hidden_rows']:6d} {r['objects']:4d} {r['tracks']:6d} "
            f"{r['recall']:6.3f} {r['idf1']:6.3f} {r['mota']:6.3f} {r['switches']:4d} {r['per_1000']:6.2f} "
            f"{r['raw_median']:9.2f} {r['smoothed_median']:8.2f} {r['ratio']:6.2f} {r['raw_p95']:7.2f} {r['smoothed_p95']:7.2f}  {','.join(r['excluded']) or '-'}"
        )
    ok = [r for r in results if "error" not in r]
    vib = [r["ratio"] for r in ok if r["vibration"]]
    static = [r["ratio"] for r in ok if not r["vibration"]]
    print(
        f"worst_idf1={min((r['idf1'] for r in ok), default=float('nan')):.3f} "
        f"worst_switches_per_1000={max((r['per_1000'] for r in ok), default=float('nan')):.2f} "
        f"worst_vibration_ratio={max(vib, default=float('nan')):.2f} worst_static_ratio={max(static, default=float('nan')):.2f}"
    )
    return 0 if len(ok) == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
