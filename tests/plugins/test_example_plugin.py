"""The out-of-tree example plugin, installed with pip as a user would, found through its entry
point and used by name in a pipeline."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from support_video import ROOT, box_at, write_video

PLUGIN = ROOT / "plugins" / "fuzzyh-batch-threshold"


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """pip-install the plugin into a folder of its own (no network, no dependencies: they are
    this environment's) and put that folder on PYTHONPATH of the commands below."""
    target = tmp_path_factory.mktemp("site")
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--no-index", "--target", str(target), str(PLUGIN)],
        check=True,
        capture_output=True,
        env=dict(os.environ, PIP_DISABLE_PIP_VERSION_CHECK="1"),
    )
    env = {k: v for k, v in os.environ.items() if k != "FUZZYH_BATCH_PLUGINS"}
    env["PYTHONPATH"] = str(target)
    return env


def fuzzyh(env, *args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fuzzyh_batch", *args], env=env, capture_output=True, text=True)


@pytest.mark.e2e
def test_installed_plugin_is_listed_and_runs_in_a_pipeline(installed, tmp_path):
    listing = json.loads(fuzzyh(installed, "plugins", "--json").stdout)
    (stage,) = [s for s in listing if s["name"] == "threshold"]
    assert stage["kind"] == "detector" and stage["plugin"] == "fuzzyh-batch-threshold:threshold"
    assert [p["name"] for p in stage["parameters"]] == ["level", "min_area", "max_area", "label"]

    write_video(tmp_path / "a.mkv", frames=3)
    (tmp_path / "p.yaml").write_text("inputs: [a.mkv]\nreader: {use: video}\ndetector: {use: threshold, level: 128}\n")
    result = fuzzyh(installed, "-q", "run", str(tmp_path / "p.yaml"))
    assert result.returncode == 0, result.stderr
    with open(tmp_path / "out" / "a.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(float(r["x1"]), float(r["y1"]), float(r["x2"]), float(r["y2"])) for r in rows] == [box_at(i) for i in range(3)]
