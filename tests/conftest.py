"""Fixtures shared by the whole suite: real small videos and the example plugin."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from support_video import TEST_PLUGIN_PATHS, write_video

from fuzzyh_batch.plugins.manager import PLUGINS_ENV, clear_registry_cache



@pytest.fixture
def video_factory(tmp_path):
    def make(name: str = "run.mkv", frames: int = 8, fps: float = 25.0) -> Path:
        return write_video(tmp_path / name, frames=frames, fps=fps)

    return make


@pytest.fixture
def test_plugins(monkeypatch):
    """Load the example out-of-tree plugin (from its source folder, as FUZZYH_BATCH_PLUGINS lets
    a user try a plugin without installing it) and the suite's own test plugin."""
    for folder in TEST_PLUGIN_PATHS:
        monkeypatch.syspath_prepend(str(folder))
    monkeypatch.setenv(PLUGINS_ENV, "fuzzyh_batch_threshold,fuzzyh_test_plugin")
    clear_registry_cache()
    yield
    clear_registry_cache()
    for name in ("fuzzyh_batch_threshold", "fuzzyh_test_plugin"):
        sys.modules.pop(name, None)
