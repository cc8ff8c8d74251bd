"""The Dask executor on a real local Dask cluster (worker processes on loopback): the same
results, manifest and exit code as the local executor, recovery from a killed client and from
recordings that kill their worker, and clear errors for a cluster that cannot run the batch."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from support_runs import PIPELINE, make_run
from support_video import TEST_PLUGIN_PATHS
from fuzzyh_batch import hookimpl
from fuzzyh_batch.cli.main import cli
from fuzzyh_batch.errors import ExecutorError
from fuzzyh_batch.pipeline import build_pipeline, load_pipeline
from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.plugins.manager import PLUGINS_ENV, clear_registry_cache
from fuzzyh_batch.runner import make_executor, run_batch

distributed = pytest.importorskip("distributed")

PLUGIN_ENV = {"PYTHONPATH": os.pathsep.join(str(p) for p in TEST_PLUGIN_PATHS), PLUGINS_ENV: "fuzzyh_batch_threshold,fuzzyh_test_plugin"}


@pytest.fixture(scope="module")
def scheduler():
    """One local cluster for the module (two single-threaded worker processes that have the
    test plugins, as a user's workers have theirs installed); its scheduler's address."""
    from fuzzyh_batch.runner.dask_executor import local_cluster

    saved_env = {k: os.environ.get(k) for k in PLUGIN_ENV}
    saved_path = list(sys.path)
    # worker processes start with this process's environment and sys.path (also when a worker
    # is restarted after dying, so both stay for the module)
    os.environ.update(PLUGIN_ENV)
    sys.path[:0] = [str(p) for p in TEST_PLUGIN_PATHS]
    try:
        with local_cluster(2) as cluster:
            yield cluster.scheduler_address
    finally:
        sys.path[:] = saved_path
        for key, value in saved_env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        clear_registry_cache()


def comparable(entry: dict) -> dict:
    """What a manifest entry says about the recording, not about when or where it ran."""
    return {k: (Path(v[0]).name if k == "outputs" and v else v) for k, v in entry.items() if k not in ("seconds", "finished", "worker", "traceback", "frame_loop")}


@pytest.mark.e2e
def test_three_recordings_one_corrupt_on_a_local_dask_cluster_match_the_local_executor(tmp_path, test_plugins, monkeypatch):
    """`run --executor dask` without --scheduler starts its own local cluster of --jobs workers."""
    for key, value in PLUGIN_ENV.items():
        monkeypatch.setenv(key, value)
    path = make_run(tmp_path, names=("a.mkv", "c.mkv"), corrupt=("b.mkv",))
    local = run_batch(load_pipeline(path, output=tmp_path / "local"))
    result = CliRunner().invoke(cli, ["-q", "run", str(path), "--output", str(tmp_path / "dask"), "--executor", "dask", "--jobs", "2"])
    assert local.exit_code == 1 and result.exit_code == 1, result.output
    assert "failed   b" in result.output and "reader (video)" in result.output
    for name in ("a", "c"):
        assert (tmp_path / "dask" / f"{name}.csv").read_bytes() == (tmp_path / "local" / f"{name}.csv").read_bytes()
    assert not (tmp_path / "dask" / "b.csv").exists()
    manifests = [json.loads((tmp_path / d / "manifest.json").read_text()) for d in ("local", "dask")]
    by_id = [{e["recording"]: comparable(e) for e in m["recordings"]} for m in manifests]
    assert by_id[0] == by_id[1] and by_id[1]["b"]["status"] == "failed"
    assert manifests[0]["pipeline_hash"] == manifests[1]["pipeline_hash"]
    assert sorted(p.name for p in (tmp_path / "dask").iterdir()) == ["a.csv", "c.csv", "manifest.json"]  # no leftovers


@pytest.mark.e2e
def test_resume_after_the_client_is_killed_mid_batch_runs_only_what_is_missing(tmp_path, test_plugins, scheduler):
    path = make_run(tmp_path, names=("a.mkv", "b.mkv", "c.mkv"), frames=300)
    reference = run_batch(load_pipeline(path, output=tmp_path / "reference"))
    out = tmp_path / "out"
    env = dict(os.environ, **PLUGIN_ENV)
    cmd = [sys.executable, "-m", "fuzzyh_batch", "-q", "run", str(path), "--output", str(out), "--executor", "dask", "--scheduler", scheduler]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    done: list[str] = []
    deadline = time.time() + 120
    while time.time() < deadline and not done and proc.poll() is None:  # kill once the first recording is in the manifest
        try:
            done = [e["recording"] for e in json.loads((out / "manifest.json").read_text())["recordings"] if e["status"] == "ok"]
        except (OSError, ValueError):
            pass
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert 1 <= len(done) < 3, f"the run finished too fast or never started: {proc.stderr.read()!r}"
    done = [e["recording"] for e in json.loads((out / "manifest.json").read_text())["recordings"] if e["status"] == "ok"]

    resumed = run_batch(load_pipeline(path, output=out), resume=True, executor=make_executor("dask", scheduler=scheduler))
    assert resumed.exit_code == 0
    assert resumed.skipped_resume == done
    assert [e["recording"] for e in resumed.entries] == [n for n in "abc" if n not in done]
    for name in "abc":
        assert (out / f"{name}.csv").read_bytes() == (tmp_path / "reference" / f"{name}.csv").read_bytes()
    assert reference.exit_code == 0
    deadline = time.time() + 30  # a task of the killed client may still be finishing on a worker
    while list(out.glob("*.partial")) and time.time() < deadline:
        time.sleep(0.05)
    assert not list(out.glob("*.partial"))


def test_batches_of_one_pipeline_into_two_output_folders_each_land_in_their_own(tmp_path, test_plugins, scheduler):
    path = make_run(tmp_path, names=("a.mkv",), frames=3)
    for out in ("one", "two"):
        result = run_batch(load_pipeline(path, output=tmp_path / out), executor=make_executor("dask", scheduler=scheduler))
        assert result.exit_code == 0 and (tmp_path / out / "a.csv").exists()
    assert (tmp_path / "one" / "a.csv").read_bytes() == (tmp_path / "two" / "a.csv").read_bytes()


class OnlyOnTheClient:
    """A plugin registered on the client only, as a plugin not installed on the workers."""

    @hookimpl
    def register_detectors(self, register):
        register("client-only", lambda params: None, description="not on the workers")


def test_a_plugin_missing_on_the_workers_is_one_clear_error_before_any_work(tmp_path, test_plugins, scheduler):
    (tmp_path / "a.mkv").write_bytes(b"")
    data = {"inputs": [str(tmp_path / "a.mkv")], "reader": {"use": "video"}, "detector": {"use": "client-only"}, "output": str(tmp_path / "out")}
    pipeline = build_pipeline(data, source="p.yaml", base_dir=tmp_path, registry=get_registry(extra_plugins=[OnlyOnTheClient()]))
    with pytest.raises(ExecutorError) as info:
        run_batch(pipeline, executor=make_executor("dask", scheduler=scheduler))
    message = str(info.value)
    assert "\n" not in message and message.startswith("Dask worker tcp://127.0.0.1:")
    assert "unknown detector stage 'client-only'" in message and "same plugins installed" in message
    assert json.loads((tmp_path / "out" / "manifest.json").read_text())["recordings"] == []


def test_a_scheduler_out_of_reach_is_one_clear_error(tmp_path, test_plugins):
    from fuzzyh_batch.runner.dask_executor import DaskExecutor

    path = make_run(tmp_path)
    with pytest.raises(ExecutorError, match=r"^--scheduler tcp://127.0.0.1:9: cannot reach a Dask scheduler there"):
        run_batch(load_pipeline(path), executor=DaskExecutor("tcp://127.0.0.1:9", connect_timeout_s=0.5))


@pytest.mark.e2e
def test_a_recording_that_kills_its_worker_is_retried_once_on_another_then_failed(tmp_path, test_plugins, scheduler):
    """(Last in the module: the workers it kills restart while the cluster closes.)"""
    detector = f"{{use: crashing, at: 2, always: [b], marker_dir: '{tmp_path}'}}"
    path = make_run(tmp_path, names=("a.mkv", "b.mkv"), text=PIPELINE.replace("{use: threshold, level: 128}", detector))
    result = run_batch(load_pipeline(path), executor=make_executor("dask", scheduler=scheduler))
    status = {e["recording"]: e for e in result.entries}
    assert result.exit_code == 1
    assert status["a"]["status"] == "ok" and status["a"]["frames_read"] == 8
    assert status["b"]["status"] == "failed"
    error = status["b"]["error"]
    assert error.startswith("executor: the Dask worker died while processing it, in 2 attempts (tcp://127.0.0.1:")
    workers = re.findall(r"tcp://[0-9.:]+", error)
    assert len(workers) == 2 and workers[0] != workers[1]  # retried on another worker
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert {e["recording"]: e["status"] for e in manifest["recordings"]} == {"a": "ok", "b": "failed"}
