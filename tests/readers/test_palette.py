"""False-colour thermal images back to temperatures: palette choice, round trips, overlays."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from fuzzyh_batch.readers.palette import PALETTE_NAMES, choose_palette, colours_from_stops, decode_colour, palette_colours

THERMAL = Path(__file__).parents[1] / "data" / "thermal"


def _scene() -> np.ndarray:
    """A smooth grey scene: a vertical ramp with a warm upright blob."""
    y, x = np.mgrid[0:120, 0:160]
    scene = 40 + 120 * y / 119.0
    scene += 80 * np.exp(-(((x - 80) / 6.0) ** 2 + ((y - 60) / 18.0) ** 2))
    return np.clip(scene, 0, 255).astype(np.uint8)


def _colourise(grey: np.ndarray, name: str) -> np.ndarray:
    rgb = palette_colours(name)
    return np.ascontiguousarray(np.rint(rgb[grey][..., ::-1]).astype(np.uint8))  # BGR


@pytest.mark.parametrize("name", [n for n in PALETTE_NAMES if n != "grey"])
def test_every_palette_is_recognised_and_decodes_back_to_the_scene(name):
    grey = _scene()
    colour = _colourise(grey, name)
    assert choose_palette(colour) == name
    decoded = decode_colour(colour).astype(int)
    # 5-bit colour cells and the 3 x 3 median: within a few levels away from edges
    assert np.median(np.abs(decoded - grey)) <= 3
    assert np.corrcoef(decoded.ravel(), grey.ravel())[0, 1] > 0.99


def test_grey_frames_stay_grey():
    grey = _scene()
    colour = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
    assert choose_palette(colour) == "grey"
    np.testing.assert_array_equal(decode_colour(colour), grey)


def test_own_colour_stops_override_the_palette():
    grey = _scene()
    stops = [(0, 0, 80), (0, 160, 0), (255, 255, 0)]  # blue - green - yellow, cold to hot
    colour = np.rint(colours_from_stops(stops)[grey][..., ::-1]).astype(np.uint8)
    decoded = decode_colour(colour, stops=stops).astype(int)
    assert np.median(np.abs(decoded - grey)) <= 3


def test_text_drawn_over_the_scene_is_filled_in():
    grey = _scene()
    colour = _colourise(grey, "rainbow")
    cv2.putText(colour, "18.6 C", (5, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (255, 255, 255), 2)
    decoded = decode_colour(colour).astype(int)
    kept = decode_colour(colour, overlay_distance=0).astype(int)
    text = np.zeros(grey.shape, np.uint8)
    cv2.putText(text, "18.6 C", (5, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.8, 255, 2)
    on_text = text > 0
    assert np.median(np.abs(kept[on_text] - grey[on_text])) > 50  # white text reads as the hottest
    assert np.median(np.abs(decoded[on_text] - grey[on_text])) <= 8


@pytest.mark.parametrize("name", ["street_two_people_flir.jpg", "lab_people_flir.jpg"])
def test_decoding_a_mirrored_photo_gives_the_mirrored_temperatures(name):
    # The fill of the text and the JPEG's off-palette pixels is the same in every direction:
    # a detector then sees the same scene in the mirror image.
    photo = cv2.imread(str(THERMAL / name))
    decoded = decode_colour(photo)
    np.testing.assert_array_equal(decode_colour(np.ascontiguousarray(photo[:, ::-1]))[:, ::-1], decoded)
    np.testing.assert_array_equal(decode_colour(np.ascontiguousarray(photo[::-1]))[::-1], decoded)


def test_the_real_flir_photos_are_told_apart():
    assert choose_palette(cv2.imread(str(THERMAL / "street_two_people_flir.jpg"))) == "rainbow-hc"
    assert choose_palette(cv2.imread(str(THERMAL / "lab_people_flir.jpg"))) == "rainbow"


def test_bad_input_is_refused_clearly():
    with pytest.raises(ValueError, match="8-bit 3-channel"):
        decode_colour(np.zeros((4, 4), np.uint8))
    with pytest.raises(ValueError, match="unknown palette"):
        palette_colours("sepia")
    with pytest.raises(ValueError, match="at least two"):
        colours_from_stops([(0, 0, 0)])
