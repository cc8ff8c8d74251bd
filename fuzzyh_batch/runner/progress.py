"""Progress bars: one per recording (frames, fps) and one for the batch; silent when the
output is not a terminal or with ``-q``."""

from __future__ import annotations

import sys

from tqdm import tqdm


def progress_enabled(quiet: bool) -> bool:
    return not quiet and sys.stderr.isatty()


def batch_bar(total: int, enabled: bool):
    return tqdm(total=total, desc="recordings", unit="rec", disable=not enabled, position=0, leave=True, file=sys.stderr)


def recording_bar(name: str, total: int | None, enabled: bool):
    return tqdm(total=total, desc=name[:30], unit="frame", disable=not enabled, position=1, leave=False, file=sys.stderr)
