"""Offline smoothing of one track's distances, per estimator.

The model is the constant-velocity one of a Kalman filter: state (distance d, rate r) at each
hit's time, ``d' = d + r dt``, ``r' = r + w`` with white-noise acceleration of spectral density
q (``Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]``). A ground-plane estimator measures distance through
the foot row, so one pixel of foot row is a fixed amount of *inverse* distance (1/d = (v -
v_horizon) / (f h)); the same holds for box heights (pinhole) and gauges. The measurement is
therefore the inverse distance u = 1/z with one noise level for the whole track, so that far
hits weigh less (their noise in metres grows with d^2) and averaging does not bias far
distances upwards (E[1/x] > 1/E[x]).

The measurement noise is Student-t (``tail_dof`` degrees of freedom, 1 by default: Cauchy), not
Gaussian. The raw errors of a track are not a symmetric bell about the truth: in noisy footage
the detector's box now and then grows a few pixels below the feet for a run of frames, so the
errors have a long tail on one side, and the mean of the estimates (what a Gaussian smoother
converges to) lands on that tail's weight, worse than most single estimates (night-noisy: median
error 0.5 % raw, 1.0 % smoothed as a Gaussian, on the 420 m person). Under the t model the
smoothed track follows the dense core of the estimates instead.

The smoothed trajectory is the posterior mode of that model given every hit. For a fixed set of
weights it is the posterior mean of a Gaussian model: what a Kalman filter followed by a
Rauch-Tung-Striebel pass computes. It is found here as the solution of the normal equations of
the same least-squares problem, a symmetric banded system (bandwidth 3 in the order d0, r0, d1,
r1, ...) solved by a banded Cholesky factorisation in O(K) (LAPACK, no Python loop over hits).
The inverse-distance measurement is linearised about the current solution (Gauss-Newton: an
iterated extended smoother) and between solves an EM step of the t model re-estimates the noise
scale from the weighted residuals and each hit's weight, (nu + 1) / (nu + (e / sigma)^2)
(iteratively reweighted least squares), until the scale settles. ``solve_constant_velocity`` is
the linear solve alone (equal to Kalman + RTS, which the tests check).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solveh_banded
from scipy.ndimage import median_filter

from fuzzyh_batch.trackers.params import SmoothingParams

MIN_STEP_S = 1e-3  # hits closer in time than this are taken this far apart (Q stays invertible)
MAD_TO_SIGMA = 1.4826
CONVERGED = 1e-2  # the reweighting stops when the noise scale changes by less than this, relative


@dataclass
class Smoothed:
    distance: np.ndarray  # (K,) metres, NaN where no value
    rate: np.ndarray  # (K,) m/s, NaN where no value
    rate_std_last: float  # standard deviation of the rate at the last measured hit
    noise: float  # the measurement noise used, as a relative distance error at the track's median distance


def solve_constant_velocity(
    t_s: np.ndarray, z: np.ndarray, info: np.ndarray, q: float, initial_rate_std: float = 50.0, covariance_at: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The posterior mean of the constant-velocity model given measurements ``z`` of the
    distance with information (1 / variance) ``info`` (0 = no measurement), at times ``t_s``:
    (distance (K,), rate (K,), covariance (2, 2) of the state at index ``covariance_at``)."""
    k = len(t_s)
    dt = np.maximum(np.diff(np.asarray(t_s, dtype=np.float64)), MIN_STEP_S)
    qi00, qi01, qi11 = 12.0 / (q * dt**3), -6.0 / (q * dt**2), 4.0 / (q * dt)
    d00 = np.asarray(info, dtype=np.float64).copy()
    d01 = np.zeros(k)
    d11 = np.zeros(k)
    d11[0] += 1.0 / initial_rate_std**2
    # process terms (s[k+1] - F s[k])^T Q^-1 (...), F = [[1, dt], [0, 1]]
    d00[:-1] += qi00
    d01[:-1] += qi00 * dt + qi01
    d11[:-1] += qi00 * dt**2 + 2.0 * qi01 * dt + qi11
    d00[1:] += qi00
    d01[1:] += qi01
    d11[1:] += qi11
    o00, o01, o10, o11 = -qi00, -qi01, -(dt * qi00 + qi01), -(dt * qi01 + qi11)
    n = 2 * k
    ab = np.zeros((4, n))
    ab[3, 0::2], ab[3, 1::2] = d00, d11
    ab[2, 1::2] = d01
    ab[2, 2::2] = o10
    ab[1, 2::2], ab[1, 3::2] = o00, o11
    ab[0, 3::2] = o01
    rhs = np.zeros((n, 1 if covariance_at is None else 3))
    rhs[0::2, 0] = np.where(info > 0, info * np.nan_to_num(z), 0.0)
    if covariance_at is not None:
        rhs[2 * covariance_at, 1] = rhs[2 * covariance_at + 1, 2] = 1.0
    x = solveh_banded(ab, rhs, lower=False, check_finite=False)
    cov = None if covariance_at is None else x[2 * covariance_at : 2 * covariance_at + 2, 1:3]
    return x[0::2, 0], x[1::2, 0], cov


def smooth_distances(t_s: np.ndarray, z: np.ndarray, config: SmoothingParams = SmoothingParams()) -> Smoothed:
    """Smooth one track's raw distances ``z`` (NaN where the estimator gave none) at times
    ``t_s`` (see the module docstring). Values are given from the first to the last measured
    hit, also inside gaps of at most ``max_gap_s``; a track with fewer than three measured hits
    keeps its raw distances."""
    t_s = np.asarray(t_s, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    k = len(z)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(z) & (z > 0)
    idx = np.flatnonzero(valid)
    nan = np.full(k, np.nan)
    if len(idx) < 3:
        return Smoothed(np.where(valid, z, np.nan), nan.copy(), math.nan, math.nan)
    u = 1.0 / z[idx]
    # first scale and linearisation point: the spread of the inverse distances about their
    # running median (robust, and it sees vibration a frame-to-frame difference would miss)
    step = float(np.median(np.diff(t_s[idx]))) if len(idx) > 1 else 1.0
    window = int(min(len(idx), max(3, round(config.noise_window_s / max(step, MIN_STEP_S)))) | 1)
    window = min(window, len(idx) if len(idx) % 2 else len(idx) - 1)
    running = median_filter(u, size=window, mode="nearest")
    floor = config.min_relative_noise * float(np.median(u))
    sigma_u = max(MAD_TO_SIGMA * float(np.median(np.abs(u - running))), floor)
    q = config.accel_mps2**2
    nu = config.tail_dof
    centre = 1.0 / running
    weight = np.ones(len(idx))
    for iteration in range(max(1, config.iterations)):
        d, r, _ = _solve_linearised(t_s, u, idx, centre, weight / sigma_u**2, q, config.initial_rate_mps)
        centre = np.maximum(d[idx], 1e-3)
        residual = u - 1.0 / centre
        # EM step of the Student-t noise model: its scale from the weighted residuals (over the
        # sum of the weights, not their count: the same fixed point, where the weights sum to
        # the count, reached in fewer steps; Kent, Tyler & Vardi 1994), then each hit's weight,
        # its posterior precision factor (nu + 1) / (nu + (e / sigma)^2)
        previous = sigma_u
        sigma_u = max(math.sqrt(float(np.sum(weight * residual**2) / np.sum(weight))), floor)
        weight = (nu + 1.0) / (nu + (residual / sigma_u) ** 2)
        if iteration and abs(sigma_u - previous) <= CONVERGED * previous:  # (the first solve had no weights)
            break
    last = int(idx[-1])
    d, r, cov = _solve_linearised(t_s, u, idx, centre, weight / sigma_u**2, q, config.initial_rate_mps, covariance_at=last)
    keep = _covered(t_s, idx, config.max_gap_s)
    return Smoothed(
        np.where(keep, d, np.nan), np.where(keep, r, np.nan), float(math.sqrt(max(cov[1, 1], 0.0))),
        float(sigma_u * np.median(1.0 / u)),
    )


def _solve_linearised(
    t_s: np.ndarray, u: np.ndarray, idx: np.ndarray, centre: np.ndarray, info_u: np.ndarray, q: float,
    initial_rate_std: float, covariance_at: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The constant-velocity solve with the inverse-distance measurements ``u`` (information
    ``info_u`` in 1/u units) of the hits ``idx`` linearised about the distances ``centre``:
    u = 1/d ~ 2/c - d/c^2, i.e. a distance 2c - c^2 u with information info_u / c^4."""
    k = len(t_s)
    info = np.zeros(k)
    info[idx] = info_u / centre**4
    z_lin = np.zeros(k)
    z_lin[idx] = 2.0 * centre - centre**2 * u
    return solve_constant_velocity(t_s, z_lin, info, q, initial_rate_std, covariance_at=covariance_at)


def _covered(t_s: np.ndarray, idx: np.ndarray, max_gap_s: float) -> np.ndarray:
    """Hits between the first and last measured one and not inside a gap of measurements
    longer than ``max_gap_s`` (measured hits themselves always count)."""
    k = len(t_s)
    keep = np.zeros(k, dtype=bool)
    keep[idx[0] : idx[-1] + 1] = True
    # for each hit: the measured hits before and after it
    after = np.searchsorted(idx, np.arange(k), side="left")
    before = after - 1
    inside = (before >= 0) & (after < len(idx))
    gap = np.full(k, np.inf)
    gap[inside] = t_s[idx[after[inside]]] - t_s[idx[before[inside]]]
    measured = np.zeros(k, dtype=bool)
    measured[idx] = True
    return keep & (measured | (gap <= max_gap_s))
