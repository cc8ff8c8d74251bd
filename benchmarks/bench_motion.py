"""Camera-pitch compensation end to end on the moving-train scenarios.

For each scenario, twice (with the scenario's vibration, and with the camera still on its
mount), the whole pipeline runs over the recording rendered on the fly: the hotspot detector's
boxes, region-growing's rails (both with the calibration of the camera as mounted, its marks
over a level straight track), the motion estimate, and every calibration-based estimator twice,
``compensate: rails`` and ``compensate: none`` (pinhole-height, not a ground-plane method,
once). The detections are matched to the truth as ``fuzzyh-batch report`` does; for the people
whose feet are in view at 400-950 m, each estimator's median and largest |error| in per cent
of the true distance are printed, and the pitch estimate's RMS error against the truth's pitch
offset (camera.csv) over the frames where it is known (measured or held), with how many frames
it was unknown.

    python benchmarks/bench_motion.py                       # approach, approach-hilly
    python benchmarks/bench_motion.py --held-out --no-still # footage not tuned on (see HELD_OUT)
    python benchmarks/bench_motion.py --scenario approach --duration 12 --keep out/
    python benchmarks/bench_motion.py --pitch-only          # the pitch estimate on every frame, no detector

``--pitch-only`` renders each scenario's frames, runs region-growing and the motion estimate on
each (no detector, no estimator) and compares every frame's estimate with the truth: the RMS
error over the frames with an estimate, how many frames had none and why, and the frames where
the estimate is more than 0.3 px off.

The pitch truth is the vanishing row of the track under the camera (camera.csv); where a
gradient change lies between the camera and the near rails the estimate is that of the track
ahead, which the people ahead stand on, so the RMS against the track AHEAD_M ahead is printed
beside it.

Last line: ``pitch_rms_px=<worst over the runs with vibration> pitch_rms_ahead_px=<worst>
fuzzyh_median_pct=<worst> fuzzyh_max_pct=<worst>``.
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np
import yaml

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.pipeline.loader import build_pipeline
from fuzzyh_batch.report.data import load_run, load_truth
from fuzzyh_batch.report.matching import match
from fuzzyh_batch.runner.batch import run_batch
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.synth.export import TruthCsv
from fuzzyh_batch.types import Frame

GROUND = ("homography", "multi-homography", "fuzzyh", "rail-gauge")
STILL = {"vibration": {"amplitude_deg": 0.0, "random_deg": 0.0, "sway_deg": 0.0, "roll_deg": 0.0}}
BAND_M = (400.0, 950.0)
AHEAD_M = 100.0  # --pitch-only: the second truth, against the track this far ahead (among the near rails)
# Footage the method was not tuned on: other seeds, another lens, other vibration.
HELD_OUT = {
    "approach-seed7": ("approach", {"seed": 7}),
    "approach-hilly-seed8": ("approach-hilly", {"seed": 8}),
    "approach-f3000": ("approach", {"seed": 9, "camera": {"fx": 3000, "pitch_deg": 1.2}}),
    "approach-shaky": ("approach", {"seed": 10, "camera": {"vibration": {"random_deg": 0.06, "sway_deg": 0.05, "roll_deg": 0.01}}}),
    "approach-hilly-calm": ("approach-hilly", {"seed": 11, "camera": {"vibration": {"random_deg": 0.02, "sway_deg": 0.02}}}),
}


def write_scenario(scenario, folder: Path) -> Path:
    path = folder / f"{scenario.name}.yaml"
    path.write_text(yaml.safe_dump(scenario.model_dump(mode="json"), sort_keys=False))
    return path


def write_truth(renderer: Renderer, folder: Path) -> Path:
    """truth.csv and camera.csv of every frame, without rendering a pixel."""
    path = folder / "truth.csv"
    sink = TruthCsv(path, renderer)
    for i in range(renderer.frame_count):
        sink.write(Frame(renderer.recording, i, renderer.timestamp_ns(i), np.zeros((1, 1), np.uint8)))
    sink.close()
    return path


def pipeline(scenario_path: Path, calibration: Path, out: Path):
    estimators = [{"use": u, "name": f"{u}.{c}", "calibration": str(calibration), "compensate": c} for u in GROUND for c in ("rails", "none")]
    estimators.append({"use": "pinhole-height", "calibration": str(calibration)})
    data = {
        "name": "bench-motion",
        "reader": {"use": "synthetic", "scenario": str(scenario_path)},
        "detector": {"use": "hotspot", "calibration": str(calibration)},
        "rails": {"use": "region-growing", "calibration": str(calibration)},
        "estimators": estimators,
        "writers": [{"use": "csv", "decimals": 4}],
        "output": str(out),
    }
    return build_pipeline(data, source="bench_motion", base_dir=out.parent)


def score(run_dir: Path, truth_path: Path, renderer: Renderer) -> dict:
    run, truth = load_run(run_dir), load_truth(truth_path)
    dets = run.detections
    matches = match(dets, truth)
    true_d = truth.distance_m[matches.truth]
    use = matches.measurable & (true_d >= BAND_M[0]) & (true_d <= BAND_M[1])
    out = {"matched": int(use.sum()), "in_band": int(((truth.distance_m >= BAND_M[0]) & (truth.distance_m <= BAND_M[1])).sum())}
    for name in dets.estimators:
        est = dets.distances[name][matches.detection][use]
        pct = 100.0 * np.abs(est - true_d[use]) / true_d[use]
        ok = np.isfinite(pct)
        out[name] = (float(np.median(pct[ok])), float(pct[ok].max()), int(ok.sum())) if ok.any() else (np.nan, np.nan, 0)
    out["pitch"] = pitch_error(run_dir, truth_path.with_name("camera.csv"), renderer)
    return out


def pitch_error(run_dir: Path, camera_csv: Path, renderer: Renderer) -> tuple[float, int, int, float]:
    """(RMS error px over frames with an estimate, frames with one, frames with detections,
    RMS error against the track AHEAD_M ahead, what the near rails show: see pitch_only)."""
    truth = {}
    with open(camera_csv, newline="") as f:
        for row in csv.DictReader(f):
            truth[int(row["frame"])] = float(row["pitch_offset_px"])
    estimate = {}
    for path in run_dir.glob("*.csv"):
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                estimate[int(row["frame"])] = row["pitch_offset_px"]
    known = [(float(v), truth[k], offset_of_track_ahead(renderer, k, AHEAD_M)) for k, v in estimate.items() if v != ""]
    if not known:
        return float("nan"), 0, len(estimate), float("nan")
    e = np.array([(a - b, a - c) for a, b, c in known])
    rms, rms_ahead = np.sqrt(np.mean(e**2, axis=0))
    return float(rms), len(known), len(estimate), float(rms_ahead)


def run_variant(name: str, scenario, folder: Path) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    scenario = scenario.model_copy(update={"name": name})
    renderer = Renderer(scenario)
    calibration = folder / "calibration.yaml"
    calibrate(renderer.marks()).save(calibration)
    truth = write_truth(renderer, folder)
    out = folder / "run"
    run_batch(pipeline(write_scenario(scenario, folder), calibration, out))
    return score(out, truth, renderer)


def table(scenario_name: str, shaken: dict, still: dict | None) -> list[str]:
    matched = f"matched {shaken['matched']} of {shaken['in_band']} with vibration"
    if still is not None:
        matched += f", {still['matched']} of {still['in_band']} still"
    lines = [
        f"## {scenario_name}: people at {BAND_M[0]:g}-{BAND_M[1]:g} m, |error| % median / max ({matched})",
        "",
        "| estimator | vibration, compensated | vibration, not compensated | still, compensated | still, not compensated | ratio to still (median, max) |",
        "|---|---|---|---|---|---|",
    ]

    def cell(result, key):
        if result is None:
            return "-"
        med, mx, n = result.get(key, (np.nan, np.nan, 0))
        return f"{med:.2f} / {mx:.2f}"

    for est in GROUND:
        comp, raw = f"{est}.rails", f"{est}.none"
        ratio = "-" if still is None else f"{shaken[comp][0] / still[comp][0]:.2f}, {shaken[comp][1] / still[comp][1]:.2f}"
        lines.append(f"| {est} | {cell(shaken, comp)} | {cell(shaken, raw)} | {cell(still, comp)} | {cell(still, raw)} | {ratio} |")
    lines.append(f"| pinhole-height | {cell(shaken, 'pinhole-height')} | | {cell(still, 'pinhole-height')} | | |")
    for label, result in (("vibration", shaken), ("still", still)):
        if result is None:
            continue
        rms, known, frames, rms_ahead = result["pitch"]
        lines.append(
            f"\npitch estimate, {label}: RMS error {rms:.3f} px over {known} of {frames} frames with detections "
            f"(against the track {AHEAD_M:g} m ahead: {rms_ahead:.3f} px)"
        )
    return lines


def pitch_only(name: str, scenario) -> tuple[float, dict]:
    """(RMS error px over the frames with an estimate, the estimate's outcome counts) on every frame."""
    from fuzzyh_batch.motion import GaugeLaw, MotionParams, RailPitch
    from fuzzyh_batch.plugins import get_registry

    renderer = Renderer(scenario)
    marks = renderer.marks()
    params = MotionParams()
    pitch = RailPitch(GaugeLaw.from_marks(marks, params.min_gauge_px), params, tuple(marks.image_size))
    spec = get_registry().get("rails", "region-growing")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "marks.yaml"
        marks.save(path)
        finder = spec.build(spec.params.model_validate({"calibration": str(path)}))
        errors, ahead_errors, off = [], [], []
        for i in range(renderer.frame_count):
            frame = renderer.frame(i)
            estimate = pitch.frame(frame, finder.find(frame))
            if estimate.offset_px is not None:
                errors.append(estimate.offset_px - renderer.pitch_offset_px(i))
                ahead_errors.append(estimate.offset_px - offset_of_track_ahead(renderer, i, AHEAD_M))
                if abs(errors[-1]) > 0.3:
                    off.append((i, round(renderer.chainage(i), 1), round(errors[-1], 2), estimate.reason))
    rms = float(np.sqrt(np.mean(np.square(errors)))) if errors else float("nan")
    rms_ahead = float(np.sqrt(np.mean(np.square(ahead_errors)))) if errors else float("nan")
    print(f"{name}: pitch RMS error {rms:.4f} px over {len(errors)} of {renderer.frame_count} frames "
          f"(against the track {AHEAD_M:g} m ahead: {rms_ahead:.4f} px); "
          f"outcomes {dict(sorted(pitch.counts.items()))}; more than 0.3 px off: {len(off)} frames {off[:6]}{' ...' if len(off) > 6 else ''}", flush=True)
    return rms, dict(pitch.counts)


def offset_of_track_ahead(renderer: Renderer, index: int, ahead_m: float) -> float:
    """The truth's pitch offset (as ``Renderer.pitch_offset_px``) taken against the track
    ``ahead_m`` ahead of the camera instead of the track under it: what the near rails show
    while a gradient change lies between the camera and them."""
    tangent = renderer.track.tangent(renderer.chainage(index) + ahead_m)
    cam, mounted = renderer.camera_at(index), renderer.mounted
    v = cam.project(cam.position + 1e7 * tangent)[0, 1]
    return float(v - mounted.project(mounted.position + 1e7 * np.array([0.0, 1.0, 0.0]))[0, 1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", action="append", help="shipped scenario name or YAML file (repeatable; default: approach, approach-hilly)")
    ap.add_argument("--held-out", action="store_true", help="the held-out variants instead (other seeds, f 3000 px, other vibration)")
    ap.add_argument("--duration", type=float, help="replaces the scenarios' duration, seconds")
    ap.add_argument("--keep", type=Path, help="keep the runs in this folder (default: a temporary one)")
    ap.add_argument("--no-still", action="store_true", help="only the runs with vibration (no comparison with a still camera)")
    ap.add_argument("--pitch-only", action="store_true", help="only the pitch estimate, on every frame (no detector, no estimator)")
    args = ap.parse_args()
    if args.held_out:
        variants = {k: load_scenario(s).with_overrides(**o) for k, (s, o) in HELD_OUT.items()}
    else:
        variants = {Path(s).stem: load_scenario(s) for s in (args.scenario or ["approach", "approach-hilly"])}
    if args.duration:
        variants = {k: v.with_overrides(duration_s=args.duration) for k, v in variants.items()}
    worst = defaultdict(float)
    if args.pitch_only:
        for name, scenario in variants.items():
            worst["pitch_rms_px"] = max(worst["pitch_rms_px"], pitch_only(name, scenario)[0])
        print(f"pitch_rms_px={worst['pitch_rms_px']:.4f}")
        return
    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp)
        for name, scenario in variants.items():
            shaken = run_variant(name, scenario, root / name)
            still = None if args.no_still else run_variant(f"{name}-still", scenario.with_overrides(camera=STILL), root / f"{name}-still")
            print("\n".join(table(name, shaken, still)) + "\n", flush=True)
            worst["pitch_rms_px"] = max(worst["pitch_rms_px"], shaken["pitch"][0])
            worst["pitch_rms_ahead_px"] = max(worst["pitch_rms_ahead_px"], shaken["pitch"][3])
            worst["fuzzyh_median_pct"] = max(worst["fuzzyh_median_pct"], shaken["fuzzyh.rails"][0])
            worst["fuzzyh_max_pct"] = max(worst["fuzzyh_max_pct"], shaken["fuzzyh.rails"][1])
    print(" ".join(f"{k}={v:.3f}" for k, v in worst.items()))


if __name__ == "__main__":
    main()
