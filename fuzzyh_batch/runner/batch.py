"""The batch runner: every recording through the pipeline's stages, one frame at a time.

Per recording: fresh stage instances; frames stream from the reader (memory does not grow with
the recording); per frame the detector, the rail finder, every estimator on all detections, the
tracker (which keeps a few numbers per hit, no image), then the writers. With a tracker, once
the last frame is through, its smoothed tracks go to every writer's ``finish``. Outputs are written under temporary names and renamed when the recording is
done; the manifest records each recording's status. A recording that cannot be opened or breaks
mid-way is recorded as failed and the batch goes on.
"""

from __future__ import annotations

import glob
import multiprocessing
import time
import traceback
from collections import Counter
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from fuzzyh_batch import __version__
from fuzzyh_batch.errors import FuzzyhError
from fuzzyh_batch.pipeline.model import Pipeline, StageConfig
from fuzzyh_batch.readers.common import is_glob, recording_id
from fuzzyh_batch.runner.manifest import (
    STATUS_FAILED,
    STATUS_OK,
    STATUS_PARTIAL,
    now_iso,
    read_manifest,
    write_manifest,
)
from fuzzyh_batch.runner.outputs import AtomicOutputs
from fuzzyh_batch.runner.progress import batch_bar, progress_enabled, recording_bar
from fuzzyh_batch.types import DistanceEstimates, FrameResult, RecordingInfo


@dataclass(frozen=True)
class RecordingRef:
    id: str
    path: Path | None
    error: str | None = None  # set when discovery itself failed for this input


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


def process_recording(pipeline: Pipeline, ref: RecordingRef, *, show_progress: bool = False) -> dict[str, Any]:
    """Run one recording through fresh stages; never raises for a problem with the recording
    or a stage: the returned manifest entry says what happened."""
    started = time.perf_counter()
    entry = _new_entry(pipeline, ref)
    entry["error"] = ref.error
    if ref.error is not None:
        entry["finished"] = now_iso()
        return entry

    outputs = AtomicOutputs(pipeline.output)
    tracker_cfg = pipeline.tracker
    info = RecordingInfo(
        ref.id, ref.path, pipeline.name, pipeline.estimator_names, None if tracker_cfg is None else tracker_cfg.name
    )
    stage: StageConfig = pipeline.reader
    writers: list[tuple[StageConfig, Any]] = []
    built: list[tuple[StageConfig, Any]] = []  # every stage instance, for their counts
    source = None
    frames = detections = 0
    bar = None
    try:
        reader = _build(stage, built)
        detector_cfg, rails_cfg = pipeline.detector, pipeline.rails
        stage = detector_cfg
        detector = _build(detector_cfg, built)
        finder = None
        if rails_cfg is not None:
            stage = rails_cfg
            finder = _build(rails_cfg, built)
        estimators = []
        for cfg in pipeline.estimators:
            stage = cfg
            estimators.append((cfg.name, _build(cfg, built)))
        tracker = None
        if tracker_cfg is not None:
            stage = tracker_cfg
            tracker = _build(tracker_cfg, built)
            tracker.open(info)
        for cfg in pipeline.writers:
            stage = cfg
            writers.append((cfg, _build(cfg, built)))

        stage = pipeline.reader
        source = reader.open(ref.path)
        for cfg, writer in writers:
            stage = cfg
            writer.open(info, outputs)

        bar = recording_bar(ref.id, getattr(source, "frame_count", None), show_progress)
        detect, find = detector.detect, (finder.find if finder is not None else None)
        writer_calls = [(cfg, w.write) for cfg, w in writers]
        last_rails = None
        stage = pipeline.reader
        for frame in source:
            stage = detector_cfg
            dets = detect(frame, last_rails)
            rails = None
            if find is not None:
                stage = rails_cfg
                rails = find(frame)
                if rails is not None:
                    last_rails = rails
            estimates: dict[str, DistanceEstimates] = {}
            for cfg, (name, est) in zip(pipeline.estimators, estimators):
                stage = cfg
                result = est.estimate(frame, dets, rails)
                if len(result) != len(dets):
                    raise FuzzyhError(f"gave {len(result)} distances for {len(dets)} detections")
                result.estimator = name
                estimates[name] = result.sanitised()
            on_track = None
            if rails is not None and len(dets):
                foot = dets.foot_points
                on_track = rails.contains(foot[:, 0], foot[:, 1])
            elif rails is not None:
                on_track = np.zeros(0, dtype=bool)
            frame_result = FrameResult(frame, dets, rails, estimates, on_track)
            if tracker is not None:
                stage = tracker_cfg
                ids = np.asarray(tracker.update(frame_result), dtype=np.int64)
                if ids.shape != (len(dets),):
                    raise FuzzyhError(f"gave {ids.size} track ids for {len(dets)} detections")
                dets.track_id = ids
            for cfg, write in writer_calls:
                stage = cfg
                write(frame_result)
            frames += 1
            detections += len(dets)
            bar.update(1)
            stage = pipeline.reader

        stage = pipeline.reader
        source.close()
        if tracker is not None:
            stage = tracker_cfg
            tracks = tracker.finish()
            entry["tracks"] = len(tracks)
            for cfg, writer in writers:
                finish = getattr(writer, "finish", None)
                if finish is not None:
                    stage = cfg
                    finish(tracks)
        for cfg, writer in writers:
            stage = cfg
            writer.close()
        entry["outputs"] = [str(p) for p in outputs.commit()]
        entry["partial_reason"] = source.partial
        entry["status"] = STATUS_PARTIAL if source.partial else STATUS_OK
    except Exception as exc:  # a broken recording or stage fails this recording, not the batch
        entry["error"] = _one_line(stage, exc)
        entry["traceback"] = traceback.format_exc(limit=8) if not isinstance(exc, FuzzyhError) else None
        for _cfg, writer in writers:
            abort = getattr(writer, "abort", None) or getattr(writer, "close", None)
            try:
                abort()
            except Exception:  # the recording already failed; keep its first error
                pass
        outputs.discard()
        entry["incomplete_outputs"] = [str(p) for p in outputs.leftovers()]
        if source is not None:
            try:
                source.close()
            except Exception:
                pass
    finally:
        if bar is not None:
            bar.close()
    if source is not None:
        skipped = Counter(getattr(source, "skipped", {}) or {})
        entry["frames_skipped"] = int(sum(skipped.values()))
        entry["skipped_reasons"] = {str(k): int(v) for k, v in skipped.items()}
    entry["frames_read"] = frames
    entry["detections"] = detections
    entry["counts"] = stage_counts(built)
    entry["seconds"] = round(time.perf_counter() - started, 3)
    entry["finished"] = now_iso()
    return entry


def _build(cfg: StageConfig, built: list[tuple[StageConfig, Any]]) -> Any:
    stage = cfg.build()
    built.append((cfg, stage))
    return stage


def stage_counts(stages: list[tuple[StageConfig, Any]]) -> dict[str, dict[str, dict[str, int]]]:
    """What the stages of a recording counted, for its manifest entry: ``{kind: {name:
    {event: count}}}`` of every stage with a ``counts()`` method (see docs/plugins.md). A
    ``counts()`` that fails or gives no mapping of names to numbers is left out: counting is
    a report on the recording, never a reason to fail it."""
    out: dict[str, dict[str, dict[str, int]]] = {}
    for cfg, stage in stages:
        counts = getattr(stage, "counts", None)
        if not callable(counts):
            continue
        try:
            got = {str(k): int(v) for k, v in dict(counts()).items()}
        except Exception:  # a broken counter: see the docstring
            continue
        out.setdefault(cfg.kind, {})[cfg.name] = got
    return out


def _one_line(stage: StageConfig, exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    kind = "" if isinstance(exc, FuzzyhError) else f"{type(exc).__name__}: "
    return f"{stage.where}: {kind}{text}".rstrip(": ")


# --- the batch ---------------------------------------------------------------------------------

_worker_pipeline: Pipeline | None = None


def _init_worker(pipeline: Pipeline) -> None:
    global _worker_pipeline
    _worker_pipeline = pipeline


def _run_in_worker(ref: RecordingRef) -> dict[str, Any]:
    assert _worker_pipeline is not None
    return process_recording(_worker_pipeline, ref)


def run_batch(
    pipeline: Pipeline,
    *,
    jobs: int = 1,
    resume: bool = False,
    quiet: bool = True,
    on_recording_done: Callable[[dict[str, Any]], None] | None = None,
) -> BatchResult:
    """Process every recording of the pipeline; the manifest is updated after each one."""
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

    with batch_bar(len(todo), show) as bar:
        if jobs <= 1 or len(todo) <= 1:
            for ref in todo:
                record(process_recording(pipeline, ref, show_progress=show))
                bar.update(1)
        else:
            # fork: the workers inherit the validated pipeline (and any plugins registered in
            # this process) instead of loading it again.
            context = multiprocessing.get_context("fork")
            with ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_init_worker, initargs=(pipeline,)) as pool:
                futures = {pool.submit(_run_in_worker, ref): ref for ref in todo}
                for future in as_completed(futures):
                    ref = futures[future]
                    try:
                        entry = future.result()
                    except Exception as exc:  # the worker process itself died
                        entry = process_failure_entry(pipeline, ref, f"worker process failed: {type(exc).__name__}: {exc}")
                    record(entry)
                    bar.update(1)

    manifest["finished"] = now_iso()
    write_manifest(output, manifest)
    order = {r.id: i for i, r in enumerate(refs)}
    result.entries.sort(key=lambda e: order.get(e["recording"], len(order)))
    return result


def _new_entry(pipeline: Pipeline, ref: RecordingRef) -> dict[str, Any]:
    return {
        "recording": ref.id,
        "path": None if ref.path is None else str(ref.path),
        "status": STATUS_FAILED,
        "frames_read": 0,
        "frames_skipped": 0,
        "skipped_reasons": {},
        "detections": 0,
        "partial_reason": None,
        "error": None,
        "outputs": [],
        "counts": {},
        "pipeline_hash": pipeline.hash(),
        "version": __version__,
        "seconds": 0.0,
        "finished": None,
    }


def process_failure_entry(pipeline: Pipeline, ref: RecordingRef, error: str) -> dict[str, Any]:
    entry = _new_entry(pipeline, ref)
    entry["error"] = error
    entry["finished"] = now_iso()
    return entry
