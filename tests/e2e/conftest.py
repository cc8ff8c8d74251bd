"""The 4 s demo, run once per session and shared by the end-to-end tests that read its
output (the demo's own test, the review page in a browser)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest
from click.testing import CliRunner

from fuzzyh_batch.cli.main import cli


@dataclass(frozen=True)
class DemoRun:
    folder: Path
    exit_code: int
    output: str


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory) -> DemoRun:
    out = tmp_path_factory.mktemp("demo") / "demo"
    result = CliRunner().invoke(cli, ["-q", "demo", "-o", str(out), "--duration", "4"])
    return DemoRun(out, result.exit_code, result.output)
