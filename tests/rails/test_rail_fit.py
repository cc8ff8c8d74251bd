"""The fitting helpers behind the rail finders: local fit, outliers, extent, rail ends."""

import numpy as np

from fuzzyh_batch.rails.fit import (
    clip,
    extent_from_bottom,
    gradient,
    local_fit,
    nan_to_zero,
    polyfit,
    polyfit_each,
    polyfit_rows,
    polyval,
    robust_line,
    robust_smooth,
    sharpen_end,
    std,
    trim_sparse_top,
)


def test_local_fit_is_exact_on_a_parabola_even_at_the_ends():
    v = np.arange(100, 300, dtype=float)
    u = 0.002 * (v - 150) ** 2 + 0.3 * v + 5
    fit, weight = local_fit(v, u, np.ones(len(v)), np.full(len(v), 12.0))
    np.testing.assert_allclose(fit, u, atol=1e-6)
    assert weight[100] == 25 and weight[0] == 13


def test_local_fit_bridges_missing_rows_and_reports_no_data():
    v = np.arange(50, dtype=float)
    u = 2.0 * v + 1.0
    w = np.ones(50)
    w[20:30] = 0  # a gap (an obstacle on the rail)
    fit, weight = local_fit(v, u, w, np.full(50, 6.0))
    np.testing.assert_allclose(fit[w > 0], u[w > 0], atol=1e-6)
    np.testing.assert_allclose(fit[22:28], u[22:28], atol=1e-6)  # a line is continued exactly
    fit, weight = local_fit(v, u, np.zeros(50), np.full(50, 3.0))
    assert np.isnan(fit).all() and (weight == 0).all()


def test_local_fit_of_a_hit_mask_gives_the_numbers_of_its_weights():
    # A mask is summed as integers (cheaper): the same numbers, to the bit, for one rail
    # and for several on the same rows, with gaps and noisy far rows.
    rng = np.random.default_rng(3)
    v = np.arange(40, 440, dtype=float)
    u = np.stack([0.0004 * (v - 300) ** 2 + 0.8 * v, 640 - 0.9 * v]) + rng.normal(0, 0.3, (2, len(v)))
    found = rng.random((2, len(v))) > 0.3
    half = np.clip(0.05 * (v - 30), 3.0, 50.0)
    for rails in (found, found[:1]):
        by_mask = local_fit(v, u[: len(rails)], rails, half)
        by_weight = local_fit(v, u[: len(rails)], rails.astype(float), half)
        for a, b in zip(by_mask, by_weight):
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
    one = local_fit(v, u[1], found[1], half)
    assert one[0].tobytes() == local_fit(v, u, found, half)[0][1].tobytes()

def test_robust_smooth_drops_a_cluster_of_wrong_hits():
    rng = np.random.default_rng(1)
    v = np.arange(200, dtype=float)
    truth = 300 - 0.4 * v
    u = truth + rng.normal(0, 0.2, 200)
    u[80:86] += 6.0  # hits on a person's edge
    fit, inliers = robust_smooth(v, u, np.ones(200, bool), np.full(200, 15.0), 1.0)
    assert not inliers[80:86].any() and inliers[:80].mean() > 0.95
    assert np.abs(fit - truth).max() < 0.3


def test_rails_smoothed_together_get_each_its_own_fit():
    """Two rails on the same rows (one with a cluster of wrong hits, so its rejection takes
    another round, one with a gap) fitted together: the same numbers as one at a time."""
    rng = np.random.default_rng(2)
    v = np.arange(150, dtype=float)
    u = np.stack([300 - 0.4 * v + rng.normal(0, 0.2, 150), 100 + 0.5 * v + 0.001 * v**2 + rng.normal(0, 0.2, 150)])
    u[0, 60:66] += 5.0
    found = np.ones((2, 150), bool)
    found[1, 90:100] = False
    half, reject = np.full(150, 10.0), np.full(150, 1.0)
    fit, inliers = robust_smooth(v, u, found, half, reject)
    for k in range(2):
        alone_fit, alone_inliers = robust_smooth(v, u[k], found[k], half, reject)
        np.testing.assert_array_equal(fit[k], alone_fit)
        np.testing.assert_array_equal(inliers[k], alone_inliers)
    assert not inliers[0, 60:66].any()


def test_extent_stops_at_the_first_long_gap_from_the_bottom():
    found = np.zeros(100, bool)
    found[60:100] = True  # the rail, from the bottom up to row 60
    found[50:55] = True  # across a gap of 5 rows: still the rail
    found[20:25] = True  # 25 rows higher: something else
    assert extent_from_bottom(found, 10) == 50
    assert extent_from_bottom(found, 30) == 20
    assert extent_from_bottom(found, 3) == 60
    assert extent_from_bottom(np.zeros(10, bool), 5) == 10


def test_sparse_hits_at_the_top_are_not_the_rail():
    found = np.zeros(60, bool)
    found[30:] = True
    found[[10, 17, 24]] = True  # noise that happened to chain
    assert trim_sparse_top(found, 10) == 30
    # Rows measured every 2nd row only: a hit on each measured row is a full rail.
    measured = np.zeros(60, bool)
    measured[::2] = True
    assert trim_sparse_top(measured.copy(), 0, measured=measured) == 0


def test_sharpen_end_finds_the_half_height_of_a_smeared_end():
    # A rail ending at row 20, its strength smeared upwards by the smoothing along it.
    rows = np.arange(60, dtype=float)
    strength = 30.0 / (1.0 + np.exp(-(rows - 20.0) / 1.5))
    found = strength > 3.0
    top = int(np.flatnonzero(found)[0])
    assert top < 18
    assert sharpen_end(found, strength, top) == 20


def test_robust_line():
    x = np.arange(20, dtype=float)
    y = 3.0 + 0.5 * x
    y[5] = 40.0
    a, b = robust_line(x, y)
    assert abs(a - 3.0) < 1e-9 and abs(b - 0.5) < 1e-9
    assert robust_line(x[:2], y[:2]) is None


def test_gradient_gives_numpys_numbers_on_any_spacing():
    rng = np.random.default_rng(4)
    for n in (2, 3, 40):
        f = rng.normal(size=n) * 50.0
        uneven = np.cumsum(rng.integers(1, 5, n)).astype(np.float64)
        assert np.array_equal(gradient(f), np.gradient(f))
        assert np.array_equal(gradient(f, step=0.5), np.gradient(f, 0.5))
        assert np.array_equal(gradient(f, np.arange(n, dtype=np.float64) + 7.0), np.gradient(f, np.arange(n) + 7.0))
        assert np.array_equal(gradient(f, uneven), np.gradient(f, uneven))


def test_polyfit_gives_numpys_coefficients():
    rng = np.random.default_rng(5)
    for n, deg in ((3, 1), (12, 1), (16, 2), (40, 2)):
        x = np.sort(rng.random(n) * 300.0)
        y = 200.0 + 0.3 * x + rng.normal(size=n)
        assert np.array_equal(polyfit(x, y, deg), np.polyfit(x, y, deg))
        assert np.array_equal(polyfit(x, y, deg, low_first=True), np.polynomial.polynomial.polyfit(x, y, deg))
        other = 100.0 - 0.2 * x + rng.normal(size=n)
        assert all(np.array_equal(a, np.polyfit(x, b, deg)) for a, b in zip(polyfit_each(x, (y, other), deg), (y, other)))
        rows = np.arange(n, dtype=np.float64)
        assert np.array_equal(polyfit_rows(y, deg), np.polynomial.polynomial.polyfit(rows, y, deg))
    # a line is recovered, highest power first or last
    x = np.arange(10.0)
    assert np.allclose(polyfit(x, 3.0 + 2.0 * x, 1), [2.0, 3.0])
    assert np.allclose(polyfit(x, 3.0 + 2.0 * x, 1, low_first=True), [3.0, 2.0])


def test_local_fit_with_uneven_weights_matches_a_direct_weighted_fit():
    # The window sums come from one cumulative sum: checked against a parabola fitted to
    # each window directly.
    rng = np.random.default_rng(6)
    v = np.arange(60, dtype=np.float64) + 100.0
    u = 0.002 * (v - 120.0) ** 2 + rng.normal(size=60)
    w = rng.random(60) + 0.5
    fit, weight = local_fit(v, u, w, np.full(60, 8.0))
    for i in (8, 20, 51):  # windows inside the rows, where the parabola is used
        lo, hi = max(i - 8, 0), min(i + 9, 60)
        c = np.polyfit(v[lo:hi] - v[i], u[lo:hi], 2, w=np.sqrt(w[lo:hi]))
        assert abs(fit[i] - c[-1]) < 1e-8
        assert abs(weight[i] - w[lo:hi].sum()) < 1e-9


def test_std_polyval_and_clip_give_numpys_numbers():
    rng = np.random.default_rng(6)
    image = (rng.random((40, 60)) * 255.0).astype(np.float32)
    for patch in (image[3:11, 5:26], image[:1, :1], image.astype(np.float64)[10:18, :7]):
        assert std(patch).dtype == np.std(patch).dtype and std(patch) == np.std(patch)
    x = rng.normal(size=50) * 100.0
    x[3] = np.nan
    for p in (np.array([2.0]), np.array([0.5, -3.0]), np.array([1e-4, 0.3, -7.0])):
        assert np.array_equal(polyval(p, x), np.polyval(p, x), equal_nan=True)
    assert np.array_equal(clip(x, -20.0, 40.0), np.clip(x, -20.0, 40.0), equal_nan=True)

def test_nan_to_zero():
    assert np.array_equal(nan_to_zero([1.0, np.nan, 3.0]), [1.0, 0.0, 3.0])
    finite = np.array([1.0, 2.0])
    assert nan_to_zero(finite) is finite  # nothing to replace: no copy


def test_gradients_of_several_arrays_at_once_are_each_ones_own():
    rng = np.random.default_rng(3)
    rows = rng.normal(size=(2, 50)).cumsum(axis=1)
    both = gradient(rows, step=0.5)
    for k in range(2):
        np.testing.assert_array_equal(both[k], np.gradient(rows[k], 0.5))

