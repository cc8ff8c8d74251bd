"""Output files written under temporary names and renamed once the recording is done, so an
interrupted run never leaves a file that looks complete."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

PARTIAL_SUFFIX = ".partial"


class AtomicOutputs:
    """Implements :class:`fuzzyh_batch.stages.OutputFiles` for one recording.

    The temporary name is ``<name>.partial``, or ``<name>.<tag>.partial`` with a ``tag``: an
    executor whose abandoned attempts may still be running somewhere (a Dask worker finishing a
    task of a client that was killed) tags each attempt, so that two attempts never write into
    one temporary file; each renames a complete file of its own."""

    def __init__(self, directory: Path, tag: str | None = None):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self._suffix = PARTIAL_SUFFIX if tag is None else f".{tag}{PARTIAL_SUFFIX}"
        self._pending: dict[Path, Path] = {}  # temporary -> final

    def path(self, name: str) -> Path:
        final = self.directory / name
        if final.parent != self.directory:
            final.parent.mkdir(parents=True, exist_ok=True)
        temporary = final.with_name(final.name + self._suffix)
        self._pending[temporary] = final
        return temporary

    @property
    def final_paths(self) -> list[Path]:
        return list(self._pending.values())

    def commit(self) -> list[Path]:
        """Rename every temporary file to its final name; returns the final paths."""
        done = []
        for temporary, final in self._pending.items():
            if temporary.exists():
                if final.is_dir() and not final.is_symlink():  # a writer's folder output (e.g. a bag)
                    shutil.rmtree(final)
                os.replace(temporary, final)
                done.append(final)
        self._pending.clear()
        return done

    def discard(self) -> None:
        """Remove the final files of an earlier run of this recording: they are out of date once
        it has failed now. The temporary files stay, named as incomplete, for inspection."""
        for final in self._pending.values():
            _remove(final)

    def leftovers(self) -> list[Path]:
        return [t for t in self._pending if t.exists()]


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()
