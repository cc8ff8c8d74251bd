"""One recording through the pipeline: fresh stages, the frame loop, atomic outputs, and the
manifest entry that says what happened. Every executor runs recordings through this."""

from __future__ import annotations

import time
import traceback
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from fuzzyh_batch import __version__
from fuzzyh_batch.errors import FuzzyhError
from fuzzyh_batch.motion.pitch import RailPitch
from fuzzyh_batch.pipeline.model import Pipeline, StageConfig
from fuzzyh_batch.runner.frame_loop import (
    DEFAULT_LOOP,
    MOTION_STAGE,
    FrameCounter,
    RecordingStages,
    StageFailure,
    choose_loop,
    run_frames,
)
from fuzzyh_batch.runner.manifest import STATUS_FAILED, STATUS_OK, STATUS_PARTIAL, now_iso
from fuzzyh_batch.runner.outputs import AtomicOutputs
from fuzzyh_batch.runner.progress import recording_bar
from fuzzyh_batch.stages import read_counts
from fuzzyh_batch.types import RecordingInfo


@dataclass(frozen=True)
class RecordingRef:
    id: str
    path: Path | None
    error: str | None = None  # set when discovery itself failed for this input


def process_recording(
    pipeline: Pipeline,
    ref: RecordingRef,
    *,
    loop: str = DEFAULT_LOOP,
    on_frames: Callable[[int], None] | None = None,
    show_progress: bool = False,
    attempt_tag: str | None = None,
) -> dict[str, Any]:
    """Run one recording through fresh stages; never raises for a problem with the recording
    or a stage: the returned manifest entry says what happened.

    ``loop`` is a frame loop (see :mod:`fuzzyh_batch.runner.frame_loop`); ``on_frames(n)`` is
    told every half second how many more frames are done; ``attempt_tag`` goes into the names of
    the temporary output files (see :class:`AtomicOutputs`)."""
    started = time.perf_counter()
    loop = choose_loop(loop, has_rails=pipeline.rails is not None)
    entry = new_entry(pipeline, ref)
    entry["error"] = ref.error
    if ref.error is not None:
        entry["finished"] = now_iso()
        return entry

    outputs = AtomicOutputs(pipeline.output, tag=attempt_tag)
    tracker_cfg = pipeline.tracker
    info = RecordingInfo(
        ref.id, ref.path, pipeline.name, pipeline.estimator_names, None if tracker_cfg is None else tracker_cfg.name
    )
    stage: StageConfig = pipeline.reader
    writers: list[tuple[StageConfig, Any]] = []
    built: list[tuple[StageConfig, Any]] = []  # every stage instance, for their counts
    source = None
    bar = None
    pitch = None
    stages: RecordingStages | None = None

    def report(n: int) -> None:
        if bar is not None:
            bar.update(n)
        if on_frames is not None:
            on_frames(n)

    counter = FrameCounter(report if on_frames or show_progress else None, interval_s=0.1 if show_progress else 0.5)
    try:
        reader = _build(stage, built)
        stage = pipeline.detector
        detector = (stage, _build(stage, built))
        rails = None
        if pipeline.rails is not None:
            stage = pipeline.rails
            rails = (stage, _build(stage, built))
        estimators = []
        for stage in pipeline.estimators:
            estimators.append((stage, _build(stage, built)))
        tracker = None
        if tracker_cfg is not None:
            stage = tracker_cfg
            tracker = (stage, _build(stage, built))
            tracker[1].open(info)
        for stage in pipeline.writers:
            writers.append((stage, _build(stage, built)))
        stage = MOTION_STAGE
        pitch = _pitch_meter(pipeline)  # measures on the rail finder's rails, whichever finder it is

        stage = pipeline.reader
        source = reader.open(ref.path)
        for stage, writer in writers:
            writer.open(info, outputs)

        bar = recording_bar(ref.id, getattr(source, "frame_count", None), show_progress)
        stages = RecordingStages(pipeline.reader, detector, rails, estimators, writers, tracker, pitch)
        run_frames(stages, source, counter, loop)

        stage = pipeline.reader
        source.close()
        if tracker is not None:  # the smoothed tracks, known once the whole recording is seen
            stage = tracker_cfg
            tracks = tracker[1].finish()
            entry["tracks"] = len(tracks)
            for stage, writer in writers:
                finish = getattr(writer, "finish", None)
                if finish is not None:
                    finish(tracks)
        for stage, writer in writers:
            writer.close()
        entry["outputs"] = [str(p) for p in outputs.commit()]
        entry["partial_reason"] = source.partial
        entry["status"] = STATUS_PARTIAL if source.partial else STATUS_OK
    except Exception as exc:  # a broken recording or stage fails this recording, not the batch
        if isinstance(exc, StageFailure):
            stage, exc = exc.stage, exc.error
        entry["error"] = _one_line(stage, exc)
        entry["traceback"] = None if isinstance(exc, FuzzyhError) else "".join(traceback.format_exception(exc, limit=8))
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
        counter.flush()
        if bar is not None:
            bar.close()
    if source is not None:
        skipped = Counter(getattr(source, "skipped", {}) or {})
        entry["frames_skipped"] = int(sum(skipped.values()))
        entry["skipped_reasons"] = {str(k): int(v) for k, v in skipped.items()}
    entry["frames_read"] = counter.frames
    entry["detections"] = counter.detections
    if pitch is not None:
        entry["pitch"] = {str(k): int(v) for k, v in sorted(pitch.counts.items())}
    entry["frame_loop"] = loop
    entry["counts"] = stage_counts(built, {} if stages is None else stages.counted_elsewhere)
    entry["seconds"] = round(time.perf_counter() - started, 3)
    entry["finished"] = now_iso()
    return entry


def _build(cfg: StageConfig, built: list[tuple[StageConfig, Any]]) -> Any:
    stage = cfg.build()
    built.append((cfg, stage))
    return stage


def stage_counts(
    stages: list[tuple[StageConfig, Any]], counted_elsewhere: dict[int, dict[str, int]] | None = None
) -> dict[str, dict[str, dict[str, int]]]:
    """What the stages of a recording counted, for its manifest entry: ``{kind: {name:
    {event: count}}}`` of every stage with a ``counts()`` method (see docs/plugins.md and
    :func:`fuzzyh_batch.stages.read_counts`: a broken counter is left out).
    ``counted_elsewhere`` has the counts of stages that ran in another process (by ``id`` of
    the instance here)."""
    out: dict[str, dict[str, dict[str, int]]] = {}
    for cfg, stage in stages:
        if counted_elsewhere and id(stage) in counted_elsewhere:
            got = counted_elsewhere[id(stage)]
        else:
            got = read_counts(stage)
        if got is not None:
            out.setdefault(cfg.kind, {})[cfg.name] = got
    return out


def _pitch_meter(pipeline: Pipeline) -> RailPitch | None:
    """A fresh pitch meter for a recording, when the pipeline measures the pitch: a rail
    finder, ``motion.pitch: rails`` and a calibration (the motion section's, or by default the
    rail finder's or a compensating estimator's)."""
    motion = pipeline.motion
    if pipeline.rails is None or motion.pitch != "rails" or motion.calibration is None:
        return None
    return RailPitch.from_params(motion)


def _one_line(stage: StageConfig, exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    kind = "" if isinstance(exc, FuzzyhError) else f"{type(exc).__name__}: "
    return f"{stage.where}: {kind}{text}".rstrip(": ")


def new_entry(pipeline: Pipeline, ref: RecordingRef) -> dict[str, Any]:
    """A manifest entry of a recording not (yet) done."""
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


def failure_entry(pipeline: Pipeline, ref: RecordingRef, error: str) -> dict[str, Any]:
    """The entry of a recording that failed outside :func:`process_recording` (its worker died)."""
    entry = new_entry(pipeline, ref)
    entry["error"] = error
    entry["finished"] = now_iso()
    return entry
