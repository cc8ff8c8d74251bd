"""The batch runner: every recording of a pipeline through its stages, wherever an executor
runs them.

Per recording (:func:`fuzzyh_batch.runner.recording.process_recording`): fresh stage
instances; frames stream from the reader (memory does not grow with the recording) through
the frame loop (rails, detector, estimators, the tracker if any, writers); with a tracker, its
smoothed tracks go to every writer's ``finish`` after the last frame; outputs are written under
temporary names and renamed when the recording is done. The batch (here) decides what to run (``--resume``), records each recording's entry in
the manifest as it finishes, and gives the exit code; the executor
(:mod:`fuzzyh_batch.runner.executors`) decides where recordings run. A recording that cannot be
opened or breaks mid-way is recorded as failed and the batch goes on.
"""

from __future__ import annotations

import glob
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from fuzzyh_batch import __version__
from fuzzyh_batch.errors import FuzzyhError
from fuzzyh_batch.pipeline.model import Pipeline
from fuzzyh_batch.readers.common import is_glob, recording_id
from fuzzyh_batch.runner.executors import Executor, make_executor
from fuzzyh_batch.runner.manifest import (
    STATUS_FAILED,
    STATUS_OK,
    STATUS_PARTIAL,
    now_iso,
    read_manifest,
    write_manifest,
)
from fuzzyh_batch.runner.progress import BatchProgress, progress_enabled
from fuzzyh_batch.runner.recording import RecordingRef


@dataclass
class BatchResult:
    output: Path
    entries: list[dict[str, Any]] = field(default_factory=list)
    skipped_resume: list[str] = field(default_factory=list)

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [e for e in self.entries if e["status"] == STATUS_FAILED]

    @property
    def exit_code(self) -> int:
        return 1 if self.failed else 0


def discover_recordings(pipeline: Pipeline) -> list[RecordingRef]:
    """Expand the pipeline's inputs (files, folders, globs) into recordings, through the
    reader's own idea of what a recording is (a video file, a bag folder, a folder of frames)."""
    reader = pipeline.reader.build()
    if not pipeline.inputs and hasattr(reader, "default_recordings"):
        paths = [Path(p) for p in reader.default_recordings()]  # e.g. a synthetic scenario
    else:
        # a reader whose recording may be a glob (a sequence of frame files) takes it whole
        whole_globs = getattr(reader, "accepts_globs", False)
        paths = []
        for text in pipeline.inputs:
            matches = sorted(glob.glob(text, recursive=True)) if is_glob(text) and not whole_globs else [text]
            paths.extend(Path(m) for m in matches)
    refs: list[RecordingRef] = []
    seen: set[Path] = set()
    for path in paths:
        try:
            found = [Path(rec) for rec in reader.recordings(path)]
        except FuzzyhError as exc:
            refs.append(RecordingRef(recording_id(path), path, f"{pipeline.reader.where}: {exc}"))
            continue
        for rec in found:
            if rec.absolute() not in seen:
                seen.add(rec.absolute())
                refs.append(RecordingRef(recording_id(rec), rec))
    return _unique_ids(refs)


def _unique_ids(refs: list[RecordingRef]) -> list[RecordingRef]:
    """Recordings with the same name get the folder name in their id when they lie in
    different folders (a/run.mp4, b/run.mp4: a_run, b_run), else their file ending
    (run.mp4, run.mkv: run_mp4, run_mkv)."""
    counts = Counter(r.id for r in refs)
    folders: dict[str, set] = {}
    for r in refs:
        if r.path is not None:
            folders.setdefault(r.id, set()).add(r.path.parent)
    out, used = [], set()
    for r in refs:
        rid = r.id
        if counts[rid] > 1 and r.path is not None:
            if len(folders[rid]) == counts[rid]:
                rid = f"{r.path.parent.name}_{rid}"
            elif r.path.suffix:
                rid = f"{rid}_{r.path.suffix.lstrip('.')}"
        base, n = rid, 2
        while rid in used:
            rid, n = f"{base}_{n}", n + 1
        used.add(rid)
        out.append(RecordingRef(rid, r.path, r.error) if rid != r.id else r)
    return out


def run_batch(
    pipeline: Pipeline,
    *,
    jobs: int = 1,
    executor: Executor | None = None,
    resume: bool = False,
    quiet: bool = True,
    on_recording_done: Callable[[dict[str, Any]], None] | None = None,
) -> BatchResult:
    """Process every recording of the pipeline on ``executor`` (default: this machine, ``jobs``
    processes); the manifest is updated after each one."""
    executor = executor or make_executor("local", jobs=jobs)
    output = Path(pipeline.output)
    output.mkdir(parents=True, exist_ok=True)
    refs = discover_recordings(pipeline)
    previous = read_manifest(output)
    pipeline_hash = pipeline.hash()
    by_id: dict[str, dict[str, Any]] = {e.get("recording"): e for e in previous.get("recordings", []) if isinstance(e, dict)}
    result = BatchResult(output)

    todo: list[RecordingRef] = []
    for ref in refs:
        old = by_id.get(ref.id)
        if (
            resume
            and old is not None
            and old.get("status") in (STATUS_OK, STATUS_PARTIAL)
            and old.get("pipeline_hash") == pipeline_hash
            and all(Path(p).exists() for p in old.get("outputs", []))
        ):
            result.skipped_resume.append(ref.id)
            continue
        todo.append(ref)

    manifest = {
        "pipeline": pipeline.name,
        "pipeline_file": pipeline.source,
        "pipeline_hash": pipeline_hash,
        "effective_pipeline": pipeline.to_dict(),
        "version": __version__,
        "executor": executor.describe(),
        "started": now_iso(),
        "finished": None,
        "recordings": list(by_id.values()),
    }
    write_manifest(output, manifest)
    show = progress_enabled(quiet)

    def record(entry: dict[str, Any]) -> None:
        by_id[entry["recording"]] = entry
        manifest["recordings"] = list(by_id.values())
        write_manifest(output, manifest)
        result.entries.append(entry)
        if on_recording_done is not None:
            on_recording_done(entry)

    with BatchProgress(len(todo), show) as progress:
        executor.run(pipeline, todo, record, progress)

    # in the order of the inputs, whatever order they finished in
    order = {r.id: i for i, r in enumerate(refs)}
    manifest["recordings"] = sorted(by_id.values(), key=lambda e: order.get(e.get("recording"), len(order)))
    manifest["finished"] = now_iso()
    write_manifest(output, manifest)
    result.entries.sort(key=lambda e: order.get(e["recording"], len(order)))
    return result
