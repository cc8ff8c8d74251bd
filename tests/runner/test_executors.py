"""The local executors, and the command line without Dask installed."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from support_runs import PIPELINE, make_run
from support_video import TEST_PLUGIN_PATHS
from fuzzyh_batch.pipeline import load_pipeline
from fuzzyh_batch.plugins.manager import PLUGINS_ENV
from fuzzyh_batch.runner import make_executor, run_batch

PLUGIN_ENV = {"PYTHONPATH": os.pathsep.join(str(p) for p in TEST_PLUGIN_PATHS), PLUGINS_ENV: "fuzzyh_batch_threshold,fuzzyh_test_plugin"}


@pytest.mark.e2e
def test_a_recording_that_kills_its_worker_process_is_retried_once_then_failed_with_how_it_died(tmp_path, test_plugins):
    detector = f"{{use: crashing, at: 2, always: [c], once: [b], marker_dir: '{tmp_path}'}}"
    path = make_run(tmp_path, names=("a.mkv", "b.mkv", "c.mkv"), text=PIPELINE.replace("{use: threshold, level: 128}", detector))
    result = run_batch(load_pipeline(path), executor=make_executor("local", jobs=2))
    status = {e["recording"]: e for e in result.entries}
    assert result.exit_code == 1 and [e["recording"] for e in result.entries] == ["a", "b", "c"]
    assert status["a"]["status"] == "ok" and "retried_after" not in status["a"]
    assert status["b"]["status"] == "ok" and status["b"]["frames_read"] == 8
    assert status["b"]["retried_after"] == ["worker process killed by SIGKILL (out of memory?)"]
    assert status["c"]["status"] == "failed"
    assert status["c"]["error"] == (
        "executor: the worker process died while processing it, in 2 attempts "
        "(killed by SIGKILL (out of memory?); killed by SIGKILL (out of memory?))"
    )
    assert not (tmp_path / "out" / "c.csv").exists()


BLOCK_DASK = """
import traceback
with open({log!r}, "a") as log:  # who tried to import it
    log.write("".join(traceback.format_stack()))
raise ImportError("No module named {name!r} (blocked by the test)")
"""


def _without_dask(tmp_path: Path) -> tuple[dict[str, str], Path]:
    """An environment in which `import dask` and `import distributed` fail, as they do where
    the dask extra is not installed, and the file where each attempt to import them is logged."""
    blocked, log = tmp_path / "blocked", tmp_path / "dask-imports.log"
    blocked.mkdir()
    for name in ("dask", "distributed"):
        (blocked / f"{name}.py").write_text(BLOCK_DASK.format(name=name, log=str(log)))
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(blocked), PLUGIN_ENV["PYTHONPATH"]]), **{PLUGINS_ENV: PLUGIN_ENV[PLUGINS_ENV]}), log


@pytest.mark.e2e
def test_without_dask_the_cli_and_the_local_executors_work_and_dask_is_a_one_line_error(tmp_path):
    path = make_run(tmp_path, names=("a.mkv", "b.mkv"))
    env, dask_imports = _without_dask(tmp_path)
    code = (
        "from fuzzyh_batch.cli.main import cli\n"
        "for jobs in ('1', '2'):\n"
        "    try:\n"
        f"        cli.main(['-q', 'run', {str(path)!r}, '--jobs', jobs, '--output', 'out' + jobs], standalone_mode=False)\n"
        "    except SystemExit as exc:\n"
        "        assert exc.code in (0, None), exc.code\n"
    )
    local = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert local.returncode == 0, local.stderr
    assert not dask_imports.exists(), dask_imports.read_text()  # nothing even tried to import dask
    assert (tmp_path / "out1" / "a.csv").read_bytes() == (tmp_path / "out2" / "a.csv").read_bytes()

    dask = subprocess.run(
        [sys.executable, "-m", "fuzzyh_batch", "run", str(path), "--executor", "dask"], env=env, capture_output=True, text=True, timeout=120
    )
    assert dask.returncode == 2
    assert dask.stderr.splitlines() == [
        "error: --executor dask needs Dask's distributed scheduler (No module named 'distributed' (blocked by the test)); "
        "install it with: pip install 'fuzzyh-batch[dask]'"
    ]
