"""calibrate-camera against calibrate: how far apart the matrices from a scenario's own camera
block and the matrices from the rail marks the generator draws are.

For each shipped scenario: the calibration from its camera (calibrate_camera on a camera model
with the scenario's camera keys) and the calibration from its rail marks (calibrate on
Renderer.marks(), default matrices), compared by the distances they give (each matrix, foot
points through the calibration's own undistortion) for track points every 5 m from 400 to
950 m, on the centre line and 2 m either side, with the scenario's track made straight and
level (the track a camera model assumes: a real track's gradients and curves are what marks
see and a camera model cannot). What is left is the lens: hilly's k1, k2 bend the marks'
homographies, while the camera's calibration undistorts.

Largest |d_camera - d_marks| / d and |d_camera - d| / d, per cent. Last line:
``max_pct=<worst camera vs marks over the scenarios>``.

    python benchmarks/bench_calibrate_camera.py
"""

from __future__ import annotations

import numpy as np

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.calibration.camera import CameraModel
from fuzzyh_batch.calibration.from_camera import calibrate_camera
from fuzzyh_batch.synth import Renderer, load_scenario, shipped_scenarios

CAMERA_KEYS = ("image_size", "fx", "fy", "cx", "cy", "k1", "k2", "height_m", "pitch_deg", "roll_deg", "yaw_deg", "lateral_m")
STRAIGHT_LEVEL = {"profile": [{"from_m": 0, "grade_pct": 0}], "curve": None, "visible_length_m": 1100}


def max_difference_pct(scenario) -> tuple[float, float]:
    """(largest relative difference camera vs marks, largest error of the camera's), per cent."""
    renderer = Renderer(scenario)
    cam = scenario.camera.model_dump()
    from_camera = calibrate_camera(CameraModel(**{k: cam[k] for k in CAMERA_KEYS}), source=scenario.name)
    from_marks = calibrate(renderer.marks())
    d = np.tile(np.arange(400.0, 951.0, 5.0), 3)
    x = np.repeat([0.0, -2.0, 2.0], len(d) // 3)
    uv = renderer.project(np.c_[x, d, np.zeros_like(d)])
    worst = camera_error = 0.0
    for name, m in from_marks.matrices.items():
        if name not in from_camera.matrices:
            continue
        dc = from_camera.matrices[name].distance(from_camera.to_ideal(uv))
        dm = m.distance(uv)
        ok = np.isfinite(dc) & np.isfinite(dm)
        worst = max(worst, float(np.max(np.abs(dc[ok] - dm[ok]) / d[ok])))
        camera_error = max(camera_error, float(np.max(np.abs(dc[ok] - d[ok]) / d[ok])))
    return 100 * worst, 100 * camera_error


def main() -> None:
    worst = 0.0
    print(f"{'scenario':<14} {'camera vs marks %':>18} {'camera vs truth %':>18}")
    for name in shipped_scenarios():
        difference, exact = max_difference_pct(load_scenario(name).with_overrides(track=STRAIGHT_LEVEL))
        worst = max(worst, difference)
        print(f"{name:<14} {difference:>18.2e} {exact:>18.2e}")
    print(f"max_pct={worst:.2e}")


if __name__ == "__main__":
    main()
