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



def test_the_progress_bars_start_no_thread():
    # The default frame loop forks only from a process without other threads; tqdm's monitor
    # thread would be one. A fresh interpreter: another test's bars may have started it here.
    import subprocess
    import sys

    code = (
        "import threading\n"
        "from fuzzyh_batch.runner import progress\n"
        "with progress.batch_bar(3, True) as b, progress.recording_bar('r', 10, True) as r:\n"
        "    r.update(5); b.update(1)\n"
        "    print(threading.active_count())\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "1"
