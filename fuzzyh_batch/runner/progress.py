"""Progress bars: one per recording (frames, fps) and one for the batch (recordings done of
the total, and frames per second over all workers); silent when the output is not a terminal
or with ``-q``."""

from __future__ import annotations

import sys
import threading
import time
from collections import deque

from tqdm import tqdm


class _Bar(tqdm):
    # No monitor thread (tqdm's default starts one): `auto` forks the rail finder's process
    # only from a process running no other thread (frame_loop.choose_loop).
    monitor_interval = 0


def progress_enabled(quiet: bool) -> bool:
    return not quiet and sys.stderr.isatty()


def batch_bar(total: int, enabled: bool):
    return _Bar(total=total, desc="recordings", unit="rec", disable=not enabled, position=0, leave=True, file=sys.stderr)


def recording_bar(name: str, total: int | None, enabled: bool):
    return _Bar(total=total, desc=name[:30], unit="frame", disable=not enabled, position=1, leave=False, file=sys.stderr)


class BatchProgress:
    """Recordings done of the total, and frames per second over every worker (over the last
    ten seconds: the rate now, not diluted by a cluster's start-up).

    ``frames(n)`` may be called from any thread (workers report through their executor);
    ``show_recordings`` says whether an executor should draw a bar per recording (only when
    recordings run one at a time in this process)."""

    WINDOW_S = 10.0

    def __init__(self, total: int, enabled: bool):
        self.show_recordings = enabled
        self.frames_done = 0
        self._bar = batch_bar(total, enabled)
        self._lock = threading.Lock()
        self._recent: deque[tuple[float, int]] = deque()  # (time, frames done then)
        self._shown = 0.0

    def frames(self, n: int) -> None:
        with self._lock:
            now = time.perf_counter()
            self.frames_done += n  # (a first report only starts the clock: when were they done?)
            self._recent.append((now, self.frames_done))
            while len(self._recent) > 2 and now - self._recent[1][0] >= self.WINDOW_S:
                self._recent.popleft()
            if now - self._shown >= 0.5:
                self._shown = now
                self._bar.set_postfix_str(self.rate(), refresh=True)

    def rate(self) -> str:
        """Frames per second over the window, as the bar shows it."""
        if len(self._recent) < 2:
            return "- frames/s"
        (t0, f0), (t1, f1) = self._recent[0], self._recent[-1]
        return f"{(f1 - f0) / max(t1 - t0, 1e-9):.0f} frames/s"

    def recording_done(self) -> None:
        with self._lock:
            self._bar.set_postfix_str(self.rate(), refresh=False)
            self._bar.update(1)

    def close(self) -> None:
        self._bar.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
