"""The batch progress: recordings done of the total, frames per second over all workers."""

from __future__ import annotations

import fuzzyh_batch.runner.progress as progress
from fuzzyh_batch.runner.progress import BatchProgress


def test_frames_per_second_is_over_every_worker_and_the_last_ten_seconds(monkeypatch):
    now = [100.0]
    monkeypatch.setattr(progress.time, "perf_counter", lambda: now[0])
    bar = BatchProgress(total=4, enabled=False)
    assert bar.rate() == "- frames/s"
    for _ in range(40):  # two workers, 60 frames/s each, each reporting every half second
        now[0] += 0.25
        bar.frames(30)
    assert bar.frames_done == 1200 and bar.rate() == "120 frames/s"
    for _ in range(40):  # one worker left, at 60 frames/s: the rate follows within ten seconds
        now[0] += 0.5
        bar.frames(30)
    assert bar.rate() == "60 frames/s"
