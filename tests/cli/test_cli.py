"""The command line: listings, exit codes, one-line errors."""

from __future__ import annotations

import json

from click.testing import CliRunner

from fuzzyh_batch.cli.main import cli


def test_plugins_json_lists_every_kind_stage_and_parameter():
    result = CliRunner().invoke(cli, ["plugins", "--json"])
    assert result.exit_code == 0
    listing = json.loads(result.output)
    video = next(s for s in listing if s["kind"] == "reader" and s["name"] == "video")
    stride = next(p for p in video["parameters"] if p["name"] == "stride")
    assert stride == {"name": "stride", "type": "int", "required": False, "default": 1, "description": "keep every n-th frame from start (1: every frame)"}
    assert {s["kind"] for s in listing} >= {"reader", "writer"}


def test_plugins_text_listing_shows_parameters_with_defaults():
    result = CliRunner().invoke(cli, ["plugins", "--kind", "writer"])
    assert result.exit_code == 0
    assert "csv" in result.output and "decimals (int, default 3)" in result.output


def test_run_exit_codes(tmp_path, video_factory, test_plugins):
    video_factory("ok.mkv", frames=2)
    (tmp_path / "bad.mkv").write_bytes(b"not a video")
    pipeline = tmp_path / "p.yaml"
    pipeline.write_text("inputs: [ok.mkv]\nreader: {use: video}\ndetector: {use: threshold, level: 128}\n")
    runner = CliRunner()
    ok = runner.invoke(cli, ["-q", "run", str(pipeline)])
    assert ok.exit_code == 0, ok.output
    failed = runner.invoke(cli, ["-q", "run", str(pipeline), "--input", str(tmp_path / "bad.mkv"), "--output", str(tmp_path / "o2")])
    assert failed.exit_code == 1
    assert "failed   bad" in failed.output and "OpenCV cannot open this video" in failed.output
    usage = runner.invoke(cli, ["run", str(pipeline), "--set", "detector.level=hot"])
    assert usage.exit_code == 2 and usage.output.count("\n") == 1
    no_such_option = runner.invoke(cli, ["run", str(pipeline), "--frobnicate"])
    assert no_such_option.exit_code == 2


def test_verbose_shows_the_traceback(tmp_path):
    result = CliRunner().invoke(cli, ["-v", "validate", str(tmp_path / "missing.yaml")])
    assert result.exit_code != 0 and result.exception is not None
