"""A pipeline with the `synthetic` reader runs with no recording files at all."""

import csv

import pytest
from click.testing import CliRunner

from fuzzyh_batch.cli.main import cli
from fuzzyh_batch.synth import Renderer, load_scenario


@pytest.mark.e2e
def test_a_pipeline_over_a_synthetic_scenario_finds_its_people(tmp_path):
    (tmp_path / "pipeline.yaml").write_text(
        "name: synthetic-check\n"
        "reader: {use: synthetic, scenario: angled-camera, duration_s: 0.1}\n"
        "detector: {use: hotspot}\n"
        "writers: [{use: csv}]\n"
        "output: out\n"
    )
    result = CliRunner().invoke(cli, ["-q", "run", str(tmp_path / "pipeline.yaml")])
    assert result.exit_code == 0, result.output
    with open(tmp_path / "out" / "angled-camera.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    r = Renderer(load_scenario("angled-camera").with_overrides(duration_s=0.1))
    assert {int(row["frame"]) for row in rows} == set(range(r.frame_count))
    # every person of the first frame has a detection whose foot point is within 2 px of the truth
    found = [row for row in rows if row["frame"] == "0"]
    for obj in r.truth(0):
        near = [
            row for row in found if abs(float(row["foot_u"]) - obj.foot[0]) < 2 and abs(float(row["foot_v"]) - obj.foot[1]) < 2
        ]
        assert near, (obj, found)
