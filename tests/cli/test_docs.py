"""The generated references in docs/ match the code: a new or changed parameter fails this test
until `fuzzyh-batch docs docs/` is run."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner

from fuzzyh_batch.cli.main import cli

DOCS = Path(__file__).resolve().parents[2] / "docs"


def test_generated_references_are_up_to_date():
    result = CliRunner().invoke(cli, ["docs", str(DOCS), "--check"])
    assert result.exit_code == 0, result.output


def test_check_reports_a_stale_file(tmp_path):
    (tmp_path / "commands.md").write_text("old\n")
    result = CliRunner().invoke(cli, ["docs", str(tmp_path), "--check"])
    assert result.exit_code == 1
    assert "out of date: pipeline-reference.md, commands.md" in result.output


def test_reference_lists_every_built_in_stage_with_its_parameters(tmp_path):
    CliRunner().invoke(cli, ["docs", str(tmp_path)])
    text = (tmp_path / "pipeline-reference.md").read_text()
    assert "### `video`" in text and "### `csv`" in text
    assert "| `stride` | int | `1` | keep every n-th frame from start (1: every frame) |" in text
