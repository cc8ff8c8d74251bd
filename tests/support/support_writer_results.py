"""Small, fully known FrameResults for the writer tests: what a pipeline would hand a writer."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fuzzyh_batch.runner.outputs import AtomicOutputs
from fuzzyh_batch.types import Detections, DistanceEstimates, Frame, FrameResult, Rails, RecordingInfo, REASON_ABOVE_HORIZON

T0_NS = 1_700_000_000_123_456_789  # the recording's own clock, far from "now"
PERIOD_NS = 16_666_667  # 60 fps
ESTIMATORS = ("homography", "fuzzyh")


def make_image(i: int, size=(640, 480), bit16: bool = False, colour: bool = False) -> np.ndarray:
    """A smooth thermal-like frame that changes with i (so frames differ)."""
    w, h = size
    v = np.linspace(0.0, 1.0, h, dtype=np.float32)[:, None]
    u = np.linspace(0.0, 1.0, w, dtype=np.float32)[None, :]
    level = 0.3 + 0.4 * v + 0.1 * np.sin(6.0 * u + 0.3 * i)
    if bit16:
        return (20000 + 8000 * level).astype(np.uint16)
    img = (255 * level).astype(np.uint8)
    return np.dstack([img, img // 2, 255 - img]) if colour else img


def make_results(
    n: int = 6, size=(640, 480), bit16: bool = False, colour: bool = False, recording: str = "rec01"
) -> list[FrameResult]:
    """n frames: two tracked people (one on the track, one beside it) in most frames, none in
    frame 2, no rails in frame 3; the fuzzyh estimator has no distance for person 7; the rails
    carry a pitch offset, but for frame 2 (a reason instead)."""
    w, h = size
    out = []
    for i in range(n):
        raw = make_image(i, size, bit16=True) if bit16 else None
        image = make_image(i, size, colour=colour) if not bit16 else (raw >> 8).astype(np.uint8)
        frame = Frame(recording, i, T0_NS + i * PERIOD_NS, image, raw)
        if i == 2:
            dets = Detections()
        else:
            dets = Detections(
                xyxy=[[0.45 * w + i, 0.40 * h, 0.47 * w + i, 0.46 * h], [0.10 * w, 0.60 * h, 0.16 * w, 0.80 * h]],
                score=[0.9, 0.75],
                label=["person", "person"],
                track_id=[3, 7],
            )
        nd = len(dets)
        rails = None if i == 3 else Rails(
            left=[[0.48 * w, 0.35 * h], [0.30 * w, h - 1]], right=[[0.50 * w, 0.35 * h], [0.70 * w, h - 1]],
            pitch_offset_px=None if i == 2 else 0.25 * i - 0.5, pitch_reason="few_near_rows" if i == 2 else None,
        )  # fmt: skip
        homography = DistanceEstimates("homography", [500.0 + i, 120.0][:nd])
        fuzzyh = DistanceEstimates("fuzzyh", [490.0 + i, np.nan][:nd], [None, REASON_ABOVE_HORIZON][:nd])
        if rails is None:
            on_track = None
        else:
            foot = dets.foot_points
            on_track = rails.contains(foot[:, 0], foot[:, 1])
        out.append(FrameResult(frame, dets, rails, {"homography": homography, "fuzzyh": fuzzyh}, on_track))
    return out


def recording_info(recording: str = "rec01") -> RecordingInfo:
    return RecordingInfo(recording, Path(f"/data/{recording}.mkv"), "test-pipeline", list(ESTIMATORS))


def run_writer(writer, results: list[FrameResult], out_dir: Path, recording: str = "rec01") -> list[Path]:
    """Drive a writer as the runner does (with the runner's own atomic outputs); returns the
    final files."""
    outputs = AtomicOutputs(out_dir)
    writer.open(recording_info(recording), outputs)
    for r in results:
        writer.write(r)
    writer.close()
    return outputs.commit()


def run_tracked_writer(writer, results: list[FrameResult], out_dir: Path, recording: str = "rec01", **tracker_params) -> list[Path]:
    """Drive a writer as the runner does with a tracker in the pipeline: a ``ground`` tracker
    (in pixels: no calibration) gives every frame's track ids before the writer sees it, and
    its smoothed tracks go to the writer's ``finish`` after the last frame."""
    from fuzzyh_batch.plugins import get_registry

    spec = get_registry().get("tracker", "ground")
    tracker = spec.build(spec.params.model_validate(tracker_params))
    info = RecordingInfo(recording, Path(f"/data/{recording}.mkv"), "test-pipeline", list(ESTIMATORS), "ground")
    tracker.open(info)
    outputs = AtomicOutputs(out_dir)
    writer.open(info, outputs)
    for r in results:
        r.detections.track_id = tracker.update(r)
        writer.write(r)
    writer.finish(tracker.finish())
    writer.close()
    return outputs.commit()
