"""The hotspot foot row on blurred, noisy feet whose edge is known to a hundredth of a pixel."""

from __future__ import annotations

import numpy as np
from scipy.special import erfc

from fuzzyh_batch.detectors.hotspot import HotspotDetector, HotspotParams
from fuzzyh_batch.types import Frame

BLUR_PX = 0.6  # Gaussian sigma of the optics, vertical
NOISE = 1.5  # grey levels, at a contrast of 12
TRIALS = 24
SUBROWS = 20  # samples per row of the blurred edge


def feet_frame(edge: float, rng: np.random.Generator) -> np.ndarray:
    """A far person 12 px tall and 4 px wide whose feet end at image row ``edge`` (pixel-edge
    coordinates, pixel centres at integers), blurred by BLUR_PX, in NOISE."""
    img = rng.normal(60.0, NOISE, (200, 160))
    img[:50] -= 30  # a cold sky gives the frame its grey range
    top = int(edge) - 12
    rows = np.arange(top - 3, int(edge) + 4)
    y = rows[:, None] - 0.5 + (np.arange(SUBROWS)[None, :] + 0.5) / SUBROWS
    covered = (0.5 * erfc((y - edge) / (BLUR_PX * np.sqrt(2)))).mean(axis=1)
    covered *= rows >= top  # the head's top needs no blur
    img[rows[0] : rows[-1] + 1, 78:82] += 12.0 * covered[:, None]
    img[top : top + 2, 78:82] -= 6.0  # a narrower head: the top two rows half as warm
    return img.astype(np.float32)


def foot_errors() -> np.ndarray:
    rng = np.random.default_rng(14)
    detector = HotspotDetector(HotspotParams())
    errors = []
    for k in range(TRIALS):
        edge = 120.5 + k / TRIALS
        dets = detector.detect(Frame("t", k, 0, feet_frame(edge, rng)), None)
        assert len(dets) == 1
        errors.append(dets.xyxy[0, 3] - edge)
    return np.array(errors)


def test_the_foot_row_of_blurred_noisy_feet_is_unbiased_to_a_twentieth_and_within_a_sixth_of_a_pixel():
    # 24 far people, their feet ending at every 1/24 of a row. The plain three-row sum with
    # the row terms from four columns each side gave an RMS of 0.18 px here.
    errors = foot_errors()
    assert abs(errors.mean()) <= 0.05, errors.round(3)
    assert np.sqrt((errors**2).mean()) <= 0.16, errors.round(3)
