"""Fixtures for the detector tests."""

import pytest

from fuzzyh_batch.detectors.scoring import score_frames


@pytest.fixture
def score():
    return score_frames
