"""Thermal normalisation on the real 16-bit FLIR frame and on exact small cases."""

from pathlib import Path

import cv2
import numpy as np
import pytest
from pydantic import ValidationError

from fuzzyh_batch.readers.normalize import NormalizeParams, Normalizer, apply, normalize_frame
from fuzzyh_batch.types import Frame

FLIR = Path(__file__).resolve().parents[1] / "data" / "thermal" / "flirpy_example_radiometric.tiff"


@pytest.fixture(scope="module")
def flir() -> np.ndarray:
    image = cv2.imread(str(FLIR), cv2.IMREAD_UNCHANGED)
    assert image.dtype == np.uint16 and image.shape == (512, 640)
    return image


def reference(image, lo, hi):
    """The documented mapping, in float: round(255 * clip((x - lo) / (hi - lo), 0, 1))."""
    return np.rint(np.clip((image.astype(np.float64) - lo) / (hi - lo), 0, 1) * 255).astype(np.uint8)


def test_flir_agc_none_is_the_full_16_bit_range(flir):
    out = apply(flir, NormalizeParams(agc="none"))
    assert out.dtype == np.uint8 and out.shape == flir.shape
    np.testing.assert_array_equal(out, reference(flir, 0, 65535))
    # raw counts 6743..7077 are all in the lowest tenth of the range: a dull frame
    assert out.max() - out.min() <= 2


def test_flir_agc_minmax_spans_0_to_255(flir):
    out = apply(flir, NormalizeParams(agc="minmax"))
    np.testing.assert_array_equal(out, reference(flir, int(flir.min()), int(flir.max())))
    assert out.min() == 0 and out.max() == 255
    assert out[flir == flir.min()].max() == 0 and out[flir == flir.max()].min() == 255


def test_flir_agc_percentile_matches_numpy_percentiles(flir):
    params = NormalizeParams(agc="percentile", low=2, high=98)
    lo, hi = Normalizer(params).levels(flir)
    assert (lo, hi) == tuple(float(v) for v in np.percentile(flir, [2, 98], method="lower"))
    out = apply(flir, params)
    np.testing.assert_array_equal(out, reference(flir, lo, hi))
    # about 2 % of the pixels at or below lo map to 0, about 2 % saturate
    assert 0.01 < np.mean(out == 0) < 0.04
    assert 0.01 < np.mean(out == 255) < 0.04
    default = Normalizer(NormalizeParams()).levels(flir)  # percentile 1..99
    assert default == tuple(float(v) for v in np.percentile(flir, [1, 99], method="lower"))


def test_flir_agc_fixed_uses_raw_counts(flir):
    out = apply(flir, NormalizeParams(agc="fixed", low=6900, high=7000))
    np.testing.assert_array_equal(out, reference(flir, 6900, 7000))
    assert np.all(out[flir <= 6900] == 0) and np.all(out[flir >= 7000] == 255)
    fractional = apply(flir, NormalizeParams(agc="fixed", low=6900.5, high=7000.25))
    assert np.abs(fractional.astype(int) - reference(flir, 6900.5, 7000.25)).max() <= 1


def test_black_hot_inverts(flir):
    white = apply(flir, NormalizeParams(agc="minmax"))
    black = apply(flir, NormalizeParams(agc="minmax", polarity="black-hot"))
    np.testing.assert_array_equal(black, 255 - white)


def test_eight_bit_and_colour_frames():
    grey = np.array([[10, 20], [30, 40]], np.uint8)
    np.testing.assert_array_equal(apply(grey, NormalizeParams(agc="minmax")), reference(grey, 10, 40))
    np.testing.assert_array_equal(apply(grey, NormalizeParams(agc="none")), grey)
    colour = np.dstack([grey, grey + 5, grey + 10]).astype(np.uint16) * 100
    out = apply(colour, NormalizeParams(agc="fixed", low=1000, high=5000))
    np.testing.assert_array_equal(out, reference(colour, 1000, 5000))


def test_float_frames_and_flat_frames():
    temps = np.array([[-5.0, 0.0], [12.5, 30.0]], np.float32)  # e.g. degrees C
    np.testing.assert_array_equal(apply(temps, NormalizeParams(agc="fixed", low=-5, high=30)), reference(temps, -5, 30))
    flat = np.full((3, 3), 7000, np.uint16)
    assert apply(flat, NormalizeParams(agc="minmax")).max() == 0


def test_normalize_frame_keeps_the_raw_image(flir):
    frame = Frame("rec", 4, 123, flir)
    out = normalize_frame(frame, NormalizeParams(agc="minmax"))
    assert (out.recording, out.index, out.timestamp_ns) == ("rec", 4, 123)
    assert out.image.dtype == np.uint8
    assert out.raw is flir


@pytest.mark.parametrize(
    "fields,message",
    [
        ({"agc": "fixed", "low": 100}, "needs both low and high"),
        ({"agc": "fixed", "low": 200, "high": 100}, "must be below high"),
        ({"agc": "percentile", "low": 5, "high": 120}, "0..100"),
        ({"agc": "minmax", "low": 5}, "not used with agc 'minmax'"),
        ({"agc": "auto"}, "agc"),
        ({"polarity": "red-hot"}, "polarity"),
    ],
)
def test_bad_parameters_are_refused(fields, message):
    with pytest.raises(ValidationError, match=message):
        NormalizeParams(**fields)
