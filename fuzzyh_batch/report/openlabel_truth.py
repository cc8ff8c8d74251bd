"""Ground truth from an OpenLABEL file (OSDaR23): the 2D boxes of one camera stream, each with
its object's distance from the camera taken from the object's 3D cuboid.

An OpenLABEL file labels one recording. Its frames are put on the run's frame numbers by
timestamp (the stream's timestamp of each frame against the results' ``timestamp_s``, nearest
within a tolerance): the ``images`` reader takes OSDaR23's times from the file names. Where no
frame matches by time, the OpenLABEL frame numbers are taken as the run's frame indices. A
labelled frame without a result row (the detector found nothing there) keeps a frame number of
its own, so its objects count as missed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fuzzyh_batch.report.data import ReportError, Run, Table

DEFAULT_TOLERANCE_S = 0.001


def _run_frames(run: Run, recording: str) -> tuple[np.ndarray, np.ndarray]:
    """(frame index, timestamp ns) of the run's frames of one recording that have result rows."""
    dets = run.detections
    rows = np.flatnonzero(dets.recording == recording)
    pairs = sorted({(int(f), float(t)) for f, t in zip(dets.frame[rows].tolist(), dets.timestamp_s[rows].tolist())})
    frames = np.array([p[0] for p in pairs], dtype=np.int64)
    times = np.array([round(p[1] * 1e9) if np.isfinite(p[1]) else -1 for p in pairs], dtype=np.int64)
    return frames, times


def openlabel_truth(
    path: Path, run: Run, *, stream: str | None = None, labels=("person",), recording: str | None = None,
    tolerance_s: float = DEFAULT_TOLERANCE_S,
) -> tuple[Table, list[str]]:  # fmt: skip
    """The truth table of an OpenLABEL file for ``recording`` of the run (default its only
    recording), and notes saying how its frames were matched."""
    from fuzzyh_batch.labels.openlabel import stream_labels

    if recording is None:
        if len(run.recordings) != 1:
            raise ReportError(
                f"{path}: an OpenLABEL file labels one recording and the run has {len(run.recordings)} "
                f"({', '.join(run.recordings)}): name it with --truth-recording"
            )
        recording = run.recordings[0]
    elif recording not in run.recordings:
        raise ReportError(f"{path}: --truth-recording {recording!r} is not a recording of the run ({', '.join(run.recordings)})")
    found = stream_labels(path, stream, None if labels is None else list(labels))
    boxes = found.boxes
    n = len(boxes)
    if n == 0:
        what = f"of {', '.join(labels)} " if labels else ""
        raise ReportError(f"{path}: stream {found.stream!r} has no 2D boxes {what}to score against")
    run_frames, run_times = _run_frames(run, recording)
    frame = boxes.frame.copy()
    notes = []
    matched_by_time = np.zeros(n, dtype=bool)
    if boxes.timestamp_ns is not None and len(run_times):
        order = np.argsort(run_times)
        times, frames_by_time = run_times[order], run_frames[order]
        k = np.clip(np.searchsorted(times, boxes.timestamp_ns), 1, max(len(times) - 1, 1))
        lo, hi = np.clip(k - 1, 0, len(times) - 1), np.clip(k, 0, len(times) - 1)
        nearest = np.where(np.abs(times[lo] - boxes.timestamp_ns) <= np.abs(times[hi] - boxes.timestamp_ns), lo, hi)
        matched_by_time = np.abs(times[nearest] - boxes.timestamp_ns) <= tolerance_s * 1e9
        frame = np.where(matched_by_time, frames_by_time[nearest], frame)
    labelled = np.unique(boxes.frame)
    if matched_by_time.any():
        # labelled frames the run has no row of get numbers no run frame has: their objects are misses
        missing = np.unique(boxes.frame[~matched_by_time])
        spare = {f: -1 - i for i, f in enumerate(missing.tolist())}
        frame[~matched_by_time] = [spare[f] for f in boxes.frame[~matched_by_time].tolist()]
        others = "; the others have no detection in the run" if len(missing) else ""
        notes.append(
            f"OpenLABEL truth {path.name} (stream {found.stream}): {len(labelled) - len(missing)} of {len(labelled)} labelled "
            f"frames matched to result rows by timestamp (within {tolerance_s * 1e3:g} ms){others}"
        )
    else:
        notes.append(
            f"OpenLABEL truth {path.name} (stream {found.stream}): no labelled frame matched a result row by timestamp; "
            "its frame numbers are taken as the run's frame indices"
        )
    no_cuboid = int(np.isnan(found.distance_m).sum())
    if no_cuboid:
        notes.append(f"{no_cuboid} of {n} labelled boxes have no 3D cuboid in their frame: no distance (they count for recall only)")
    xyxy = boxes.xyxy
    foot = np.stack([(xyxy[:, 0] + xyxy[:, 2]) * 0.5, xyxy[:, 3]], axis=1)
    stamps = boxes.timestamp_ns * 1e-9 if boxes.timestamp_ns is not None else np.full(n, np.nan)
    table = Table(
        recording=np.full(n, recording, dtype=object), frame=frame.astype(np.int64), timestamp_s=stamps,
        object=found.object_name.astype(object), xyxy=xyxy, foot=foot, label=boxes.label, distance_m=found.distance_m,
    )  # fmt: skip
    return table, notes
