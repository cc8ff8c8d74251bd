"""The band search: sub-pixel rail centres on every row, either polarity, any bit depth."""

import cv2
import numpy as np

from fuzzyh_batch.rails.ridge import scale_index, search_band, working_image
from fuzzyh_batch.types import Frame


def _line_image(u_of_v, width_px=1.2, contrast=10.0, noise=0.5, dtype=np.uint8, gain=1.0, seed=0):
    """A thin anti-aliased line (4x supersampled coverage) on a noisy flat ground."""
    h, w = 120, 200
    sub = 4
    vs = (np.arange(h * sub) + 0.5) / sub - 0.5
    c = u_of_v(vs)[:, None]
    j = np.arange(w)[None, :]
    cover = np.clip(np.minimum(j + 0.5, c + width_px / 2) - np.maximum(j - 0.5, c - width_px / 2), 0, None)
    img = 100.0 + contrast * cover.reshape(h, sub, w).mean(axis=1)
    img = cv2.GaussianBlur(img, (0, 0), 0.5) + np.random.default_rng(seed).normal(0, noise, (h, w))
    return np.clip(np.rint(img * gain), 0, np.iinfo(dtype).max).astype(dtype)


def test_sub_pixel_centre_on_a_tilted_line():
    line = lambda v: 60.3 + 0.45 * v  # noqa: E731
    img = working_image(_line_image(line))
    v = np.arange(10, 110, dtype=float)
    pred = line(v) + 1.7  # the prediction is off by 1.7 px
    hits = search_band(img, v, pred, np.full(len(v), 3.0), np.full(len(v), 1.2), 1.0, 3.0)
    assert hits.found.mean() > 0.95
    err = hits.u[hits.found] - line(v[hits.found])
    assert abs(err.mean()) < 0.1 and np.abs(err).max() < 0.5


def test_dark_rails_need_the_other_sign():
    line = lambda v: 80.0 + 0.2 * v  # noqa: E731
    img = working_image(_line_image(line, contrast=-10.0))
    v = np.arange(10, 110, dtype=float)
    dark = search_band(img, v, line(v), np.full(len(v), 3.0), np.full(len(v), 1.2), -1.0, 3.0)
    bright = search_band(img, v, line(v), np.full(len(v), 3.0), np.full(len(v), 1.2), 1.0, 3.0)
    assert dark.found.mean() > 0.95
    assert np.abs(dark.u[dark.found] - line(v[dark.found])).mean() < 0.15
    assert bright.found.mean() < 0.2  # beside a dark line there is no bright one


def test_16_bit_counts_give_the_same_hits_as_8_bit():
    line = lambda v: 90.0 - 0.3 * v  # noqa: E731
    v = np.arange(10, 110, dtype=float)
    args = (v, line(v), np.full(len(v), 3.0), np.full(len(v), 1.2), 1.0, 3.0)
    h8 = search_band(working_image(_line_image(line)), *args)
    frame16 = Frame("x", 0, 0, _line_image(line, dtype=np.uint16, gain=300.0))
    assert frame16.image.dtype == np.uint16 and frame16.image.max() > 30000
    h16 = search_band(working_image(frame16), *args)
    assert h16.found.mean() > 0.95
    both = h8.found & h16.found
    assert np.abs(h16.u[both] - h8.u[both]).max() < 0.1  # thresholds are in noise units


def test_working_image_of_colour_and_mono():
    bgr = np.zeros((4, 5, 3), np.uint8)
    bgr[..., 1] = 200
    out = working_image(bgr)
    assert out.shape == (4, 5) and out.dtype == np.float32 and abs(out[0, 0] - 200 * 0.587) < 1
    assert working_image(np.full((3, 3), 7, np.uint16)).dtype == np.float32


def test_no_hit_beside_a_warm_blob():
    """The dark flank of a bright person looks like a dark ridge to a second derivative;
    the search must not take it for a rail."""
    img = np.full((80, 120), 100.0, np.float32)
    img[:, 50:60] = 200.0  # a warm person, 10 px wide
    img = img + np.random.default_rng(0).normal(0, 0.5, img.shape).astype(np.float32)
    v = np.arange(10, 70, dtype=float)
    hits = search_band(img, v, np.full(len(v), 62.0), np.full(len(v), 3.0), np.full(len(v), 1.0), -1.0, 3.0)
    assert hits.found.mean() < 0.05


def test_scale_follows_rail_width():
    assert list(scale_index(np.array([0.2, 2.6, 4.2, 20.0]))) == [0, 1, 2, 3]


def test_rows_searched_on_their_own_give_the_same_hits_in_any_order():
    """Without smoothing along the rail, rows of several rails (of different widths, so
    different scales, in no order) searched in one go give each row's own hit."""
    line = lambda v: 70.0 + 0.3 * v  # noqa: E731
    img = working_image(_line_image(line, width_px=2.0))
    v = np.arange(20, 60, dtype=float)
    widths = np.where(v < 40, 1.0, 7.0)  # two scales
    alone = [
        search_band(img, v[part], line(v[part]) + 0.6, np.full(part.sum(), 3.0), widths[part], 1.0, 3.0, along=False, slope=np.full(part.sum(), 0.3))
        for part in (v < 40, v >= 40)
    ]
    order = np.r_[np.flatnonzero(v >= 40), np.flatnonzero(v < 40)]  # the wider rows first
    mixed = search_band(img, v[order], line(v[order]) + 0.6, np.full(len(v), 3.0), widths[order], 1.0, 3.0, along=False, slope=np.full(len(v), 0.3))
    expected_u = np.r_[alone[1].u, alone[0].u]
    assert mixed.found.sum() > 30
    np.testing.assert_array_equal(mixed.u, expected_u)
    np.testing.assert_array_equal(mixed.strength, np.r_[alone[1].strength, alone[0].strength])


def test_several_bands_searched_at_once_give_each_band_its_own_hits():
    """Two rails of a track (the rows of each smoothed along it on its own, of several scales)
    searched in one go, and a third band of another width: the hits and the noise levels
    measured are those of one search per band, in the same order."""
    from fuzzyh_batch.rails.ridge import Band, search_bands

    left = lambda v: 40.0 + 0.3 * v  # noqa: E731
    right = lambda v: 150.0 - 0.2 * v  # noqa: E731
    img = working_image(np.maximum(_line_image(left, width_px=2.0), _line_image(right, width_px=2.0, seed=1)))
    v = np.arange(10, 110, dtype=float)
    widths = np.where(v < 50, 1.0, 7.0)
    bands = [
        Band(v, left(v) + 0.4, np.full(len(v), 3.0), widths, ground_px=np.full(len(v), 8.0)),
        Band(v[::2], right(v[::2]) - 0.3, np.full(len(v[::2]), 3.0), widths[::2], ground_px=np.full(len(v[::2]), 8.0)),
        Band(v[:30], left(v[:30]), np.full(30, 6.0), widths[:30], ground_px=np.full(30, 8.0)),  # wider: on its own
    ]
    alone_noise, together_noise = {}, {}
    alone = [
        search_band(img, b.v, b.u_pred, b.search_px, b.rail_width_px, 1.0, 3.0, noise=alone_noise, ground_px=b.ground_px)
        for b in bands
    ]
    together = search_bands(img, bands, 1.0, 3.0, noise=together_noise)
    assert all(a.found.mean() > 0.9 for a in alone)
    for a, t in zip(alone, together):
        np.testing.assert_array_equal(t.u, a.u)
        np.testing.assert_array_equal(t.strength, a.strength)
        np.testing.assert_array_equal(t.found, a.found)
    assert together_noise == alone_noise
