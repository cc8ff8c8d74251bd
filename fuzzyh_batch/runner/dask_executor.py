"""The Dask executor: each recording is one task on a worker of a Dask cluster (the
``distributed`` scheduler). ``pip install 'fuzzyh-batch[dask]'``; see docs/scale-out.md.

How a recording reaches a worker: the client sends the *effective pipeline* (every stage with
every parameter, as plain data, the manifest's ``effective_pipeline``) and the recording's
path. The worker validates the pipeline again against its own plugins (cached per worker) and
checks that it hashes as on the client, so a worker without a plugin, or with another version
of one, says so in one line instead of failing to unpickle a class. Before any recording is
sent, every worker is asked to do that and to find the output folder and the recordings
(a filesystem shared by all workers): a cluster that cannot run the batch is an error
(exit 2) before any work is done.

The batch (resume, manifest, exit code) is the runner's, as for the local executors. A task
whose worker dies is rescheduled by the scheduler on another worker; each attempt is written
down in the output folder, so that a recording is attempted at most twice whatever the
scheduler's ``allowed-failures``, and then recorded as failed with the workers that died.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import uuid
from pathlib import Path
from urllib.parse import urlsplit
from typing import Any

from fuzzyh_batch import __version__
from fuzzyh_batch.errors import ExecutorError, FuzzyhError
from fuzzyh_batch.pipeline.model import Pipeline
from fuzzyh_batch.runner.executors import ATTEMPTS, Executor
from fuzzyh_batch.runner.frame_loop import DEFAULT_LOOP, choose_loop
from fuzzyh_batch.runner.recording import RecordingRef, failure_entry, process_recording

INSTALL_HINT = "pip install 'fuzzyh-batch[dask]'"
WORK_FOLDER = ".fuzzyh-batch"  # in the output folder: this batch's attempts, removed at the end
WORKERS_TIMEOUT_S = 60.0
MAX_RESUBMITS = 2
# For the scheduler of a local cluster (and recommended for any, docs/scale-out.md): a task
# whose worker died is tried once more.
SCHEDULER_CONFIG = {"distributed.scheduler.allowed-failures": ATTEMPTS - 1}


def local_cluster(workers: int):
    """A Dask cluster on this machine: ``workers`` single-threaded worker processes (the frame
    loop has threads of its own) listening on loopback only, the scheduler in this process."""
    distributed = import_distributed()
    import dask

    with dask.config.set(SCHEDULER_CONFIG):
        return distributed.LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )


def import_distributed():
    """``distributed``, or a one-line error saying how to install it."""
    try:
        import distributed
    except ImportError as exc:
        raise ExecutorError(f"--executor dask needs Dask's distributed scheduler ({exc}); install it with: {INSTALL_HINT}") from None
    return distributed


class DaskExecutor(Executor):
    """Recordings as tasks on the Dask scheduler at ``scheduler`` (``tcp://host:8786``), or
    without one on a local cluster of ``workers`` worker processes listening on loopback only."""

    def __init__(self, scheduler: str | None = None, workers: int = 1, loop: str = DEFAULT_LOOP, connect_timeout_s: float = 20.0):
        super().__init__(loop)
        self.scheduler = scheduler
        self.workers = workers
        self.connect_timeout_s = connect_timeout_s
        self.distributed = import_distributed()

    def describe(self) -> str:
        where = self.scheduler or f"local cluster of {self.workers} worker(s)"
        return f"dask, {where} ({self.loop} frame loop)"

    def run(self, pipeline, refs, record, progress):
        if not refs:
            return
        batch = uuid.uuid4().hex[:10]
        work = Path(pipeline.output) / WORK_FOLDER / batch
        work.mkdir(parents=True, exist_ok=True)
        try:
            with self._client() as client:
                doc = pipeline_document(pipeline)
                check_workers(client, doc, work, refs)
                self._run(client, pipeline, doc, refs, batch, work, record, progress)
        finally:
            shutil.rmtree(work, ignore_errors=True)
            try:
                work.parent.rmdir()  # only when no other batch is using it
            except OSError:
                pass

    def _client(self):
        distributed = self.distributed
        if self.scheduler is not None:
            try:
                return distributed.Client(self.scheduler, timeout=self.connect_timeout_s)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ExecutorError(f"--scheduler {self.scheduler}: cannot reach a Dask scheduler there: {exc}") from None
        cluster = local_cluster(self.workers)
        return _OwnedClient(distributed.Client(cluster), cluster)

    def _run(self, client, pipeline: Pipeline, doc, refs, batch: str, work: Path, record, progress) -> None:
        distributed = self.distributed
        topic = f"fuzzyh-frames-{batch}"
        client.subscribe_topic(topic, lambda event: progress.frames(int(event[1])))

        def submit(ref: RecordingRef, resubmitted: int = 0):
            key = f"fuzzyh-{batch}-{ref.id}-{resubmitted}"
            loop = (self.loop, threads_per_host(workers))
            return client.submit(run_on_worker, doc, ref, batch, str(work), loop, key=key, pure=False)

        waiting = list(reversed(refs))  # popped from the end: in order
        workers: dict[str, Any] = {}  # address -> the scheduler's information on the worker
        futures: dict[Any, tuple[RecordingRef, int]] = {}
        pending = distributed.as_completed()

        def fill() -> None:
            """One recording in flight per worker thread: none waits in a busy worker's queue
            (where it would wait while another worker is idle, and be counted as suspect if
            that worker dies)."""
            workers.clear()
            workers.update(client.scheduler_info(n_workers=-1).get("workers", {}))
            free = max(1, sum(int(w.get("nthreads", 1)) for w in workers.values())) - len(futures)
            while waiting and free > 0:
                ref = waiting.pop()
                future = submit(ref)
                futures[future] = (ref, 0)
                pending.add(future)
                free -= 1

        fill()
        try:
            for future in pending:
                ref, resubmitted = futures.pop(future)
                entry = None
                try:
                    value = future.result()
                except distributed.KilledWorker:
                    attempts = _Attempts(work, ref.id).started
                    # the scheduler gave up before our retry (its allowed-failures is 0)
                    if len(attempts) < ATTEMPTS and resubmitted < MAX_RESUBMITS:
                        again = submit(ref, resubmitted + 1)
                        futures[again] = (ref, resubmitted + 1)
                        pending.add(again)
                        continue
                    value = {"worker_died": attempts}
                except FuzzyhError as exc:  # raised on the worker: it cannot run this pipeline
                    entry = failure_entry(pipeline, ref, f"executor: {exc}")
                except Exception as exc:  # the task could not run there at all
                    first_line = (str(exc).strip().splitlines() or [""])[0]
                    entry = failure_entry(pipeline, ref, f"executor: {type(exc).__name__}: {first_line}")
                if entry is None:
                    entry = value if "worker_died" not in value else failure_entry(pipeline, ref, dask_worker_died_message(value["worker_died"]))
                record(entry)
                progress.recording_done()
                fill()
        finally:
            for future in futures:  # interrupted: nothing more is wanted
                future.cancel()
            try:
                client.unsubscribe_topic(topic)
            except Exception:  # the client is already gone
                pass


class _OwnedClient:
    """A client together with the local cluster it was made for; closing closes both."""

    def __init__(self, client, cluster):
        self.client, self.cluster = client, cluster

    def __enter__(self):
        return self.client

    def __exit__(self, *exc):
        try:
            self.client.close()
        finally:
            self.cluster.close()


# --- what the client sends, and what runs on the workers --------------------------------------


def pipeline_document(pipeline: Pipeline) -> dict[str, Any]:
    """The pipeline as workers get it: the effective pipeline as plain data, to validate again."""
    data = pipeline.to_dict()
    data["inputs"] = []  # each task names its recording
    return {"data": data, "source": pipeline.source, "base_dir": str(pipeline.base_dir), "hash": pipeline.hash(), "version": __version__}


_worker_pipelines: dict[str, Pipeline] = {}  # per worker process, by pipeline document


def worker_pipeline(doc: dict[str, Any], here: str) -> Pipeline:
    """The pipeline of ``doc`` validated against this worker's fuzzyh-batch and plugins;
    ``here`` names the worker in errors."""
    key = json.dumps(doc, sort_keys=True)  # the hash leaves out the output folder: not enough
    cached = _worker_pipelines.get(key)
    if cached is not None:
        return cached
    if doc["version"] != __version__:
        raise ExecutorError(f"{here} has fuzzyh-batch {__version__}, the client {doc['version']}: install the same version on every worker")
    from fuzzyh_batch.pipeline import build_pipeline

    try:
        pipeline = build_pipeline(doc["data"], source=doc["source"], base_dir=Path(doc["base_dir"]))
    except FuzzyhError as exc:
        raise ExecutorError(
            f"{here} cannot run the pipeline: {exc} (every worker needs fuzzyh-batch and the same plugins installed: docs/scale-out.md)"
        ) from None
    if pipeline.hash() != doc["hash"]:
        raise ExecutorError(
            f"{here}: the pipeline validates to other parameters than on the client (hash {pipeline.hash()}, client {doc['hash']}): "
            "a plugin differs in version; install the same plugins on every worker"
        )
    if len(_worker_pipelines) >= 8:  # a long-lived worker serves batch after batch
        _worker_pipelines.pop(next(iter(_worker_pipelines)))
    _worker_pipelines[key] = pipeline
    return pipeline


def check_worker(doc: dict[str, Any], work: str, paths: list[str], dask_worker=None) -> str | None:
    """Run on every worker before the batch (``Client.run`` passes ``dask_worker``): None when
    it can run it, else why not."""
    here = f"Dask worker {dask_worker.address}"
    try:
        worker_pipeline(doc, here)
    except FuzzyhError as exc:
        return str(exc)
    if not Path(work).is_dir():
        return f"{here} cannot see the output folder {Path(work).parent.parent} (it must be on a filesystem every worker shares: docs/scale-out.md)"
    missing = [p for p in paths if not os.path.exists(p)]
    if missing:
        more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
        return f"{here} cannot see recording {missing[0]}{more} (recordings must be on a filesystem every worker shares)"
    return None


def threads_per_host(workers: dict[str, Any]) -> dict[str, int]:
    """How many worker threads each host runs (recordings that run there at once), from the
    scheduler's information on the workers."""
    hosts: dict[str, int] = {}
    for address, info in workers.items():
        host = urlsplit(address).hostname or address
        hosts[host] = hosts.get(host, 0) + int(info.get("nthreads", 1))
    return hosts


def check_workers(client, doc: dict[str, Any], work: Path, refs: list[RecordingRef]) -> None:
    """Raise :class:`ExecutorError` unless every worker of the cluster can run the batch."""
    try:
        client.wait_for_workers(1, timeout=WORKERS_TIMEOUT_S)
    except TimeoutError:
        raise ExecutorError(f"no Dask worker joined the scheduler within {WORKERS_TIMEOUT_S:.0f} s (start some with `dask worker`)") from None
    paths = [str(r.path) for r in refs if r.path is not None and r.error is None]
    answers = client.run(check_worker, doc, str(work), paths, on_error="return")
    for address, answer in sorted(answers.items()):
        if isinstance(answer, BaseException):
            detail = f"{type(answer).__name__}: {answer}"
            if isinstance(answer, ImportError):
                detail += " (install fuzzyh-batch on every worker)"
            raise ExecutorError(f"Dask worker {address}: {detail}")
        if answer is not None:
            raise ExecutorError(answer)


def run_on_worker(doc: dict[str, Any], ref: RecordingRef, batch: str, work: str, loop: tuple[str, dict[str, int]]) -> dict[str, Any]:
    """The task of one recording: its manifest entry (or, if this recording has already killed
    ``ATTEMPTS`` workers, ``{"worker_died": attempts}``). ``loop`` is the frame loop asked for
    and how many recordings run at once on each host (for ``auto``)."""
    from distributed import get_worker

    worker = get_worker()
    asked, hosts = loop
    pipeline = worker_pipeline(doc, f"Dask worker {worker.address}")
    loop = choose_loop(asked, hosts.get(urlsplit(worker.address).hostname or worker.address, 1), pipeline.rails is not None)
    log = _Attempts(Path(work), ref.id)
    if log.finished is not None:  # done before, but the result was lost with its worker: Dask asks again
        return log.finished
    log.add({"worker": worker.address, "pid": os.getpid()})
    died = log.started[:-1]
    if len(log.started) > ATTEMPTS:
        return {"worker_died": died}
    topic = f"fuzzyh-frames-{batch}"
    entry = process_recording(
        pipeline, ref, loop=loop, on_frames=lambda n: worker.log_event(topic, n), attempt_tag=f"{batch}-{len(log.started)}"
    )
    entry["worker"] = worker.address
    if died:
        entry["retried_after"] = [f"Dask worker {a['worker']} pid {a['pid']} died" for a in died]
    log.add({"finished": entry})
    return entry


class _Attempts:
    """A recording's attempts in this batch, one JSON line each in the (shared) output folder:
    who started it, and its entry once it finished."""

    def __init__(self, work: Path, recording: str):
        self.path = work / f"{recording}.attempts"
        self.started: list[dict[str, Any]] = []
        self.finished: dict[str, Any] | None = None
        try:
            lines = self.path.read_text().splitlines()
        except OSError:
            lines = []
        for line in filter(str.strip, lines):
            self._note(json.loads(line))

    def _note(self, item: dict[str, Any]) -> None:
        if "finished" in item:
            self.finished = item["finished"]
        else:
            self.started.append(item)

    def add(self, item: dict[str, Any]) -> None:
        with open(self.path, "a") as f:
            f.write(json.dumps(item) + "\n")
        self._note(item)


def dask_worker_died_message(attempts: list[dict[str, Any]]) -> str:
    workers = "; ".join(f"{a['worker']} pid {a['pid']}" for a in attempts) or "no attempt recorded"
    return (
        f"executor: the Dask worker died while processing it, in {len(attempts)} attempts ({workers}); "
        "the worker's log says why (out of memory, a crash in native code)"
    )
