"""A calibrated flat track and people on it, frame by frame: what the tracker tests feed a tracker."""

from __future__ import annotations

import numpy as np
from calib_flat_track import FlatTrackCamera
from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.types import Detections, DistanceEstimates, Frame, FrameResult, RecordingInfo

CAMERA = FlatTrackCamera(focal_px=5000.0, camera_height_m=3.5, pitch_deg=0.9)
IMAGE = np.zeros((4, 4), np.uint8)


def write_calibration(path):
    calibrate(CAMERA.marks([400, 500, 600, 700, 800, 900, 950])).save(path)
    return path


def build_tracker(**params):
    """A ``ground`` tracker built through the registry, as a pipeline builds it, and opened."""
    spec = get_registry().get("tracker", "ground")
    tracker = spec.build(spec.params.model_validate(params))
    tracker.open(RecordingInfo("scene", None, "test", ["exact"], "ground"))
    return tracker


def frame_result(index: int, people, fps: float = 30.0, row_jitter_px: float = 0.0, rng=None) -> FrameResult:
    """The frame's detections of ``people``: (lateral m, distance m) pairs, None for one not
    detected; foot points with a little pixel noise and a row shift common to the frame."""
    seen = [p for p in people if p is not None]
    if seen:
        lat, dist = (np.array(v, dtype=float) for v in zip(*seen))
        dets = CAMERA.person_boxes(dist, lat)
        noise = np.zeros_like(dets.xyxy)
        if rng is not None:
            noise[:, [0, 2]] += rng.normal(0.0, 0.3, (len(seen), 1))
            noise[:, [1, 3]] += rng.normal(0.0, 0.3, (len(seen), 1))
        noise[:, [1, 3]] += row_jitter_px
        dets = Detections(dets.xyxy + noise, label=dets.label)
        metres = dist
    else:
        dets, metres = Detections(), np.zeros(0)
    return FrameResult(Frame("scene", index, int(round(index * 1e9 / fps)), IMAGE), dets, None,
                       {"exact": DistanceEstimates("exact", metres)}, None)  # fmt: skip
