"""Where the recordings of a batch run: in this process one after the other, in local worker
processes (``--jobs N``), or on a Dask cluster (``--executor dask``, in
:mod:`fuzzyh_batch.runner.dask_executor`, imported only when asked for).

An executor only runs recordings and hands back their manifest entries; which recordings to
run (``--resume``), the manifest and the exit code are the batch runner's, the same for all.
A recording whose worker process dies (a crash in native code, the kernel's out-of-memory
killer) is run once more in a fresh worker, then recorded as failed with the reason.
"""

from __future__ import annotations

import multiprocessing
import signal
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any, Callable

from fuzzyh_batch.errors import ExecutorError
from fuzzyh_batch.pipeline.model import Pipeline
from fuzzyh_batch.runner.frame_loop import DEFAULT_LOOP, choose_loop, single_threaded_opencv
from fuzzyh_batch.runner.progress import BatchProgress
from fuzzyh_batch.runner.recording import RecordingRef, failure_entry, process_recording

EXECUTORS = ("local", "dask")
ATTEMPTS = 2  # a recording whose worker died is retried once

Record = Callable[[dict[str, Any]], None]


class Executor(ABC):
    """Runs recordings; ``record(entry)`` is called in the caller's thread as each finishes."""

    def __init__(self, loop: str = DEFAULT_LOOP):
        self.loop = loop

    @abstractmethod
    def run(self, pipeline: Pipeline, refs: list[RecordingRef], record: Record, progress: BatchProgress) -> None: ...

    @abstractmethod
    def describe(self) -> str:
        """Where recordings run, for the manifest."""


class InProcess(Executor):
    """One recording after the other in this process."""

    def describe(self) -> str:
        return f"local, in process ({self.loop} frame loop)"

    def run(self, pipeline, refs, record, progress):
        for ref in refs:
            record(process_recording(pipeline, ref, loop=self.loop, on_frames=progress.frames, show_progress=progress.show_recordings))
            progress.recording_done()


@dataclass
class _Child:
    ref: RecordingRef
    process: Any
    deaths: list[str] = field(default_factory=list)  # how the earlier attempts' processes ended
    entry: dict[str, Any] | None = None


class LocalProcesses(Executor):
    """Up to ``jobs`` recordings at once, each in a worker process of its own, forked from this
    one (it inherits the validated pipeline and every plugin registered here)."""

    def __init__(self, jobs: int, loop: str = DEFAULT_LOOP):
        super().__init__(loop)
        self.jobs = jobs

    def describe(self) -> str:
        return f"local, {self.jobs} worker processes ({self.loop} frame loop)"

    def run(self, pipeline, refs, record, progress):
        if self.jobs <= 1 or len(refs) <= 1:
            InProcess(self.loop).run(pipeline, refs, record, progress)
            return
        # Workers forked from a process whose OpenCV runs worker threads could not make it
        # single-threaded (see single_threaded_opencv): it is made so here, before any fork.
        with single_threaded_opencv():
            self._run_forked(pipeline, refs, record, progress)

    def _run_forked(self, pipeline, refs, record, progress):
        context = multiprocessing.get_context("fork")
        loop = choose_loop(self.loop, min(self.jobs, len(refs)), pipeline.rails is not None)
        waiting: deque[tuple[RecordingRef, list[str]]] = deque((ref, []) for ref in refs)
        running: dict[Connection, _Child] = {}
        try:
            while waiting or running:
                while waiting and len(running) < self.jobs:
                    ref, deaths = waiting.popleft()
                    receive, send = context.Pipe(duplex=False)
                    process = context.Process(target=_run_child, args=(pipeline, ref, loop, send), name=f"fuzzyh-{ref.id}")
                    process.start()
                    send.close()
                    running[receive] = _Child(ref, process, deaths)
                for conn in wait(list(running)):
                    child = running[conn]
                    try:
                        kind, value = conn.recv()
                    except (EOFError, OSError):  # the worker process has ended
                        del running[conn]
                        conn.close()
                        child.process.join()
                        entry = self._finished(pipeline, child, waiting)
                        if entry is not None:
                            record(entry)
                            progress.recording_done()
                        continue
                    if kind == "frames":
                        progress.frames(value)
                    else:
                        child.entry = value
        finally:
            for conn, child in running.items():  # interrupted: leave no worker behind
                child.process.terminate()
                child.process.join()
                conn.close()

    @staticmethod
    def _finished(pipeline: Pipeline, child: _Child, waiting: deque) -> dict[str, Any] | None:
        if child.entry is not None:
            if child.deaths:
                child.entry["retried_after"] = [f"worker process {d}" for d in child.deaths]
            return child.entry
        deaths = child.deaths + [process_death(child.process.exitcode)]
        if len(deaths) < ATTEMPTS:
            waiting.appendleft((child.ref, deaths))
            return None
        return failure_entry(pipeline, child.ref, worker_died_message(deaths))


def _run_child(pipeline: Pipeline, ref: RecordingRef, loop: str, conn: Connection) -> None:
    try:
        entry = process_recording(pipeline, ref, loop=loop, on_frames=lambda n: conn.send(("frames", n)))
        conn.send(("entry", entry))
    finally:
        conn.close()


def process_death(exitcode: int | None) -> str:
    """How a worker process ended, in words."""
    if exitcode is None:
        return "ended"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        hint = " (out of memory?)" if -exitcode == signal.SIGKILL else ""
        return f"killed by {name}{hint}"
    return f"exited with status {exitcode}"


def worker_died_message(deaths: list[str]) -> str:
    """The manifest error of a recording whose worker died in every attempt."""
    return f"executor: the worker process died while processing it, in {len(deaths)} attempts ({'; '.join(deaths)})"


def make_executor(name: str = "local", *, jobs: int = 1, scheduler: str | None = None, loop: str = DEFAULT_LOOP) -> Executor:
    """The executor called ``name`` (``local`` or ``dask``)."""
    if name == "local":
        if scheduler is not None:
            raise ExecutorError("--scheduler is for --executor dask")
        return LocalProcesses(jobs, loop) if jobs > 1 else InProcess(loop)
    if name == "dask":
        from fuzzyh_batch.runner.dask_executor import DaskExecutor  # only now: Dask is optional

        return DaskExecutor(scheduler=scheduler, workers=jobs, loop=loop)
    raise ExecutorError(f"unknown executor {name!r}; executors: {', '.join(EXECUTORS)}")
