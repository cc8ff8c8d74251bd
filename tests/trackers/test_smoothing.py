"""Offline smoothing of a track's distances (fuzzyh_batch.trackers.smoothing)."""

from __future__ import annotations

import numpy as np
import pytest

from fuzzyh_batch.trackers.params import SmoothingParams
from fuzzyh_batch.trackers.smoothing import smooth_distances, solve_constant_velocity

FOCAL_HEIGHT = 5000.0 * 3.5  # f h: one pixel of foot row is d^2 / (f h) metres


def kalman_rts(t, z, var, q, rate_std):
    """Textbook Kalman filter and Rauch-Tung-Striebel smoother, constant velocity, for the check."""
    k = len(t)
    xf, pf, xp, pp = np.zeros((k, 2)), np.zeros((k, 2, 2)), np.zeros((k, 2)), np.zeros((k, 2, 2))
    x, p = np.zeros(2), np.diag([1e12, rate_std**2])
    for i in range(k):
        if i:
            dt = t[i] - t[i - 1]
            f = np.array([[1.0, dt], [0.0, 1.0]])
            x, p = f @ x, f @ p @ f.T + q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        xp[i], pp[i] = x, p
        if np.isfinite(var[i]):
            gain = p[:, 0] / (p[0, 0] + var[i])
            x, p = x + gain * (z[i] - x[0]), p - np.outer(gain, p[0])
        xf[i], pf[i] = x, p
    xs = xf.copy()
    for i in range(k - 2, -1, -1):
        f = np.array([[1.0, t[i + 1] - t[i]], [0.0, 1.0]])
        xs[i] = xf[i] + pf[i] @ f.T @ np.linalg.inv(pp[i + 1]) @ (xs[i + 1] - xp[i + 1])
    return xs


def test_the_banded_solve_is_the_kalman_rts_smoother():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.01, 0.05, 60))
    var = rng.uniform(1.0, 30.0, 60)
    z = 500.0 - 20.0 * t + rng.standard_normal(60) * np.sqrt(var)
    var[10:15] = np.nan  # a gap
    info = np.where(np.isfinite(var), 1.0 / np.nan_to_num(var, nan=1.0), 0.0)
    d, r, _ = solve_constant_velocity(t, np.nan_to_num(z), info, q=0.3, initial_rate_std=50.0)
    reference = kalman_rts(t, z, var, 0.3, 50.0)
    np.testing.assert_allclose(d, reference[:, 0], atol=1e-4)
    np.testing.assert_allclose(r, reference[:, 1], atol=1e-4)


def approach(seconds=8.0, fps=60.0, start=900.0, speed=22.0, jitter_px=2.0, seed=0):
    """An approach at constant speed, distances measured through a foot row with pixel noise."""
    t = np.arange(int(seconds * fps)) / fps
    d = start - speed * t
    rng = np.random.default_rng(seed)
    z = 1.0 / (1.0 / d + rng.normal(0.0, jitter_px / FOCAL_HEIGHT, len(t)))
    return t, d, z


def test_smoothing_removes_most_of_the_noise_of_an_approach_and_finds_its_speed():
    t, d, z = approach()
    s = smooth_distances(t, z)
    raw_error = np.median(np.abs(z - d) / d)
    smoothed_error = np.median(np.abs(s.distance - d) / d)
    assert raw_error > 0.05  # a noisy far approach: 2 px at 600-900 m
    assert smoothed_error < raw_error / 5
    assert np.median(s.rate) == pytest.approx(-22.0, abs=1.0)
    assert 0 < s.rate_std_last < 5.0


def test_constant_distances_stay_as_they_are():
    t = np.arange(300) / 60.0
    s = smooth_distances(t, np.full(300, 612.5))
    np.testing.assert_allclose(s.distance, 612.5, rtol=1e-6)
    assert np.abs(s.rate).max() < 1e-3


def test_gaps_are_bridged_when_short_and_outliers_do_not_pull():
    t, d, z = approach(seconds=6.0, jitter_px=0.3)
    z = z.copy()
    z[60:90] = np.nan  # half a second without a distance: bridged
    z[200:290] = np.nan  # 1.5 s: not bridged (max_gap_s 1)
    z[150] = 5000.0  # a far outlier (a foot point near the horizon)
    z[151] = 40.0  # and a near one
    s = smooth_distances(t, z, SmoothingParams(max_gap_s=1.0))
    assert np.isfinite(s.distance[60:90]).all()
    assert np.isnan(s.distance[200:290]).all()
    assert np.all(np.abs(s.distance[140:160] - d[140:160]) / d[140:160] < 0.01)


def test_too_few_measurements_keep_the_raw_values():
    s = smooth_distances(np.array([0.0, 0.1, 0.2]), np.array([500.0, np.nan, 510.0]))
    assert s.distance[0] == 500.0 and np.isnan(s.distance[1]) and s.distance[2] == 510.0


def static_with_runs_on_one_side(distance=420.0, seconds=10.0, fps=60.0, seed=0):
    """A person standing still, seen through a foot row with 0.1 px noise (0.24 % at 420 m), whose
    box grows 0.8-1.8 px below the feet in runs of 5-15 frames (about a third of the frames):
    estimates 2-4 % too near, the errors' tail all on one side (the night-noisy scenario's)."""
    rng = np.random.default_rng(seed)
    n = int(seconds * fps)
    foot_px = rng.normal(0.0, 0.1, n)
    i = 0
    while i < n:
        i += int(rng.integers(10, 30))
        run = int(rng.integers(5, 16))
        foot_px[i : i + run] += rng.uniform(0.8, 1.8)
        i += run
    t = np.arange(n) / fps
    z = 1.0 / (1.0 / distance + foot_px / FOCAL_HEIGHT)
    return t, z


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_static_track_whose_errors_lean_to_one_side_is_not_pulled_onto_that_side(seed):
    t, z = static_with_runs_on_one_side(seed=seed)
    s = smooth_distances(t, z)
    raw_error = np.median(np.abs(z - 420.0) / 420.0)
    smoothed_error = np.median(np.abs(s.distance - 420.0) / 420.0)
    mean_error = abs(np.mean(z) - 420.0) / 420.0  # where a Gaussian smoother of the estimates lands
    assert mean_error > raw_error  # the tail makes the mean worse than most single estimates
    assert smoothed_error < raw_error / 2


def test_a_gaussian_tail_gives_the_mean_of_the_estimates():
    t, z = static_with_runs_on_one_side(seed=0)
    gaussian = smooth_distances(t, z, SmoothingParams(tail_dof=1e6))
    np.testing.assert_allclose(np.median(gaussian.distance), 1.0 / np.mean(1.0 / z), rtol=2e-3)
