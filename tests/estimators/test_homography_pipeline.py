"""The calibrated estimators side by side in a real batch run (synthetic reader, hotspot
detector, region-growing rails, csv writer): one distance column each."""

import csv

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.cli.main import cli
from fuzzyh_batch.synth import Renderer, load_scenario

NAMES = ["homography", "multi-homography", "consecutive", "pinhole-height", "rail-gauge"]


@pytest.mark.e2e
def test_every_estimator_in_a_run(tmp_path):
    renderer = Renderer(load_scenario("paper-site"))
    calibrate(renderer.marks()).save(tmp_path / "cal.yaml")
    pipeline = {
        "reader": {"use": "synthetic", "scenario": "paper-site", "duration_s": 0.05},
        "detector": {"use": "hotspot", "long_range": {"mode": "rails"}},
        "rails": {"use": "region-growing"},
        "estimators": [
            {"use": "homography", "calibration": "cal.yaml"},
            {"use": "multi-homography", "calibration": "cal.yaml"},
            {"use": "multi-homography", "name": "consecutive", "calibration": "cal.yaml", "ranges": "consecutive"},
            {"use": "pinhole-height", "calibration": "cal.yaml"},
            {"use": "rail-gauge", "calibration": "cal.yaml"},
        ],
        "writers": [{"use": "csv"}],
        "output": "out",
    }
    (tmp_path / "pipe.yaml").write_text(yaml.safe_dump(pipeline, sort_keys=False))
    result = CliRunner().invoke(cli, ["run", str(tmp_path / "pipe.yaml")])
    assert result.exit_code == 0, result.output
    rows = list(csv.DictReader((tmp_path / "out" / "paper-site.csv").open()))
    assert rows and all(f"distance_{n}" in rows[0] for n in NAMES)
    for row in rows:
        for n in NAMES:
            value = row[f"distance_{n}"]
            assert value == "" or 0 < float(value) < 1e6
    # The person standing between the rails at 400 m: every estimator within 2 %.
    truth = next(t for t in renderer.truth(0) if t.distance_m == 400)
    mine = [r for r in rows if r["frame"] == "0" and abs(float(r["foot_v"]) - truth.foot[1]) < 1.0
            and abs(float(r["foot_u"]) - truth.foot[0]) < 2.0]
    assert len(mine) == 1 and mine[0]["on_track"] in ("1", "true", "True")
    got = np.array([float(mine[0][f"distance_{n}"]) for n in NAMES])
    np.testing.assert_allclose(got, 400, rtol=0.02)
