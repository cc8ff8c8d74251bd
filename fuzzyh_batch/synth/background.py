"""The static scene (sky, terrain, ballast, sleepers, rails) as an ideal pinhole image of
apparent temperatures, with analytic anti-aliasing.

Every pixel's ray meets the track surface at track coordinates (l, s). Over the pixel's square
footprint, l and s vary linearly (Jacobian from neighbouring pixels), so the share of the pixel
covered by a stripe (a rail: l in [g/2 - w/2, g/2 + w/2]; sleepers: a periodic pattern in s) is
the integral of the stripe over a trapezoid distribution, in closed form. Thin far rails thus get
their true sub-pixel coverage instead of being rounded to whole pixels.
"""

from __future__ import annotations

import numpy as np

from fuzzyh_batch.synth.camera import Camera
from fuzzyh_batch.synth.scenario import Scenario
from fuzzyh_batch.synth.track import Track


def _ramp2(x):
    return np.square(np.maximum(x, 0.0)) * 0.5


def _interval_antiderivative2(x, lo, hi):
    """Second antiderivative of the indicator of [lo, hi] (zero far to the left)."""
    return _ramp2(x - lo) - _ramp2(x - hi)


def _periodic_antiderivative2(x, period, width, phase):
    """Second antiderivative of a periodic indicator: stripes [phase + n*period, phase + n*period + width)."""
    y = x - phase
    n = np.floor(y / period)
    r = y - n * period
    full = width * period * n * (n - 1) / 2.0 + n * (width * period - width * width / 2.0)
    partial = n * width * r + np.where(r < width, r * r / 2.0, width * width / 2.0 + width * (r - width))
    return full + partial


def trapezoid_coverage(centre, du, dv, antiderivative2, **kw):
    """Mean of an indicator over a pixel whose coordinate is ``centre + du*x + dv*y`` for
    x, y uniform in [-1/2, 1/2]: the indicator integrated over the trapezoid distribution."""
    a = np.abs(du)
    b = np.abs(dv)
    big = np.maximum(a, b)
    # a degenerate (zero-width) side makes the closed form 0/0: widen it a little
    floor = np.maximum(big * 0.02, 1e-6)
    a = np.maximum(a, floor)
    b = np.maximum(b, floor)
    s, d = (a + b) / 2.0, (a - b) / 2.0
    f = antiderivative2
    num = f(centre + s, **kw) - f(centre + d, **kw) - f(centre - d, **kw) + f(centre - s, **kw)
    return np.clip(num / (a * b), 0.0, 1.0)


def _derivative(values: np.ndarray, axis: int) -> np.ndarray:
    """Central difference where both neighbours exist, one-sided at edges and next to NaN."""
    fwd = np.full_like(values, np.nan)
    bwd = np.full_like(values, np.nan)
    sl = [slice(None)] * values.ndim
    a, b = list(sl), list(sl)
    a[axis], b[axis] = slice(0, -1), slice(1, None)
    diff = values[tuple(b)] - values[tuple(a)]
    fwd[tuple(a)] = diff
    bwd[tuple(b)] = diff
    out = np.where(np.isfinite(fwd) & np.isfinite(bwd), (fwd + bwd) / 2.0, np.where(np.isfinite(fwd), fwd, bwd))
    return np.where(np.isfinite(out), out, 0.0)


class TextureWaves:
    """A few plane waves of temperature over the terrain, low-passed by each pixel's footprint."""

    def __init__(self, rng: np.random.Generator, amplitude_k: float, wavelengths=(3.0, 6.0, 11.0, 19.0, 33.0, 55.0)):
        lam = np.array(wavelengths)
        angle = rng.uniform(0, np.pi, len(lam))
        self.fl = np.cos(angle) / lam
        self.fs = np.sin(angle) / lam * 0.35  # stretched along the track, as fields and embankments are
        self.phase = rng.uniform(0, 2 * np.pi, len(lam))
        amp = np.sqrt(lam)
        self.amp = amp / np.sqrt(np.sum(amp**2) / 2.0) * amplitude_k  # RMS = amplitude_k

    def __call__(self, l, s, dl_du, dl_dv, ds_du, ds_dv):
        out = np.zeros_like(l)
        for fl, fs, ph, amp in zip(self.fl, self.fs, self.phase, self.amp):
            w = 2 * np.pi
            gu = w * (fl * dl_du + fs * ds_du)
            gv = w * (fl * dl_dv + fs * ds_dv)
            damp = np.exp(-(gu * gu + gv * gv) / 24.0)  # variance of a box footprint: g^2/12, halved
            seen = damp > 1e-3  # where the wave is not averaged away
            out[seen] += amp * damp[seen] * np.cos(w * (fl * l[seen] + fs * s[seen]) + ph)
        return out


def render_background(scenario: Scenario, camera: Camera, track: Track, origin: tuple[float, float], size: tuple[int, int]):
    """Apparent temperature (float32, degrees C) of each pixel of an ideal pinhole image of
    ``camera`` whose pixel (0, 0) is at ideal image point ``origin`` and which has ``size``
    (width, height)."""
    width, height = size
    ox, oy = origin
    temps = scenario.scene.temperatures_c
    tm = scenario.track
    rng = np.random.default_rng([scenario.seed, 11])
    u = np.arange(width, dtype=np.float64) + ox
    v = np.arange(height, dtype=np.float64) + oy
    uu, vv = np.meshgrid(u, v)
    dirs = camera.ideal_rays(uu, vv)
    t, l, s = track.intersect(camera.position, dirs)
    hit = np.isfinite(t)
    ray_len = np.linalg.norm(dirs, axis=-1)

    # --- sky, by elevation
    elevation = np.arcsin(np.clip(dirs[..., 2] / ray_len, -1, 1))
    sky = temps.sky_horizon + (temps.sky_zenith - temps.sky_horizon) * np.sqrt(np.clip(np.sin(elevation), 0, 1))

    # --- surface
    lf = np.where(hit, l, np.nan)
    sf = np.where(hit, s, np.nan)
    dl_du, dl_dv = _derivative(lf, 1), _derivative(lf, 0)
    ds_du, ds_dv = _derivative(sf, 1), _derivative(sf, 0)
    l0 = np.where(hit, l, 0.0)
    s0 = np.where(hit, s, 0.0)

    value = temps.ground + TextureWaves(rng, scenario.scene.ground_texture_k)(l0, s0, dl_du, dl_dv, ds_du, ds_dv)
    ballast_tex = TextureWaves(rng, 0.3 * scenario.scene.ground_texture_k, wavelengths=(0.7, 1.1, 1.7))

    # the track's materials, only on the pixels whose footprint can reach the track bed
    half_b = tm.ballast_width_m / 2.0
    sl = tm.sleepers
    half_g, half_w = tm.gauge_m / 2.0, tm.rail_width_m / 2.0
    reach_l = np.abs(dl_du) + np.abs(dl_dv)
    reach_s = np.abs(ds_du) + np.abs(ds_dv)
    widest = max(half_b, sl.length_m / 2.0, half_g + half_w)
    near = np.nonzero(hit & (np.abs(l0) - reach_l < widest) & (s0 - reach_s < tm.visible_length_m))
    ln, sn = l0[near], s0[near]
    lu, lv, su, sv = dl_du[near], dl_dv[near], ds_du[near], ds_dv[near]

    def cov_l(lo, hi):
        return trapezoid_coverage(ln, lu, lv, _interval_antiderivative2, lo=lo, hi=hi)

    track_s = trapezoid_coverage(sn, su, sv, _interval_antiderivative2, lo=-50.0, hi=tm.visible_length_m)
    bed = value[near]
    bed = bed + cov_l(-half_b, half_b) * track_s * (temps.ballast + ballast_tex(ln, sn, lu, lv, su, sv) - bed)
    sleeper_s = trapezoid_coverage(
        sn, su, sv, _periodic_antiderivative2, period=sl.spacing_m, width=sl.width_m, phase=(sl.spacing_m - sl.width_m) / 2.0
    )
    bed = bed + cov_l(-sl.length_m / 2, sl.length_m / 2) * sleeper_s * track_s * (temps.sleepers - bed)
    rails = cov_l(-half_g - half_w, -half_g + half_w) + cov_l(half_g - half_w, half_g + half_w)
    bed = bed + np.clip(rails, 0, 1) * track_s * (temps.rails - bed)
    value[near] = bed

    # atmosphere: distant surface fades towards the air temperature
    tau = np.exp(-np.where(hit, t * ray_len, 0.0) / scenario.scene.attenuation_length_m)
    value = value * tau + temps.atmosphere * (1.0 - tau)

    ground_share = _horizon_share(camera, track, hit, uu, vv)
    # the share of ground in a pixel whose centre misses: take the surface value just below
    below = _fill_down(np.where(hit, value, np.nan))
    surface = np.where(hit, value, below)
    surface = np.where(np.isfinite(surface), surface, sky)
    out = ground_share * surface + (1.0 - ground_share) * sky
    return out.astype(np.float32)


def _fill_down(values: np.ndarray) -> np.ndarray:
    """Each NaN replaced by the first finite value below it in its column (rows grow down)."""
    out = values.copy()
    for i in range(out.shape[0] - 2, -1, -1):
        row = out[i]
        nan = ~np.isfinite(row)
        if nan.any():
            row[nan] = out[i + 1][nan]
    return out


def _horizon_share(camera: Camera, track: Track, hit: np.ndarray, uu: np.ndarray, vv: np.ndarray) -> np.ndarray:
    """Share of each pixel below the horizon: 0/1 from the centre ray, refined in the two
    rows around each column's sky/ground edge by bisecting the edge's row."""
    share = hit.astype(np.float64)
    h, w = hit.shape
    has_hit = hit.any(axis=0)
    first = np.argmax(hit, axis=0)  # first hit row per column
    cols = np.nonzero(has_hit & (first > 0))[0]
    if len(cols) == 0:
        return share
    rows = first[cols]
    u = uu[0, cols]
    lo = vv[rows - 1, cols]  # misses
    hi = vv[rows, cols]  # hits
    for _ in range(14):
        mid = (lo + hi) / 2.0
        t, _, _ = track.intersect(camera.position, camera.ideal_rays(u, mid))
        ok = np.isfinite(t)
        hi = np.where(ok, mid, hi)
        lo = np.where(ok, lo, mid)
    edge = (lo + hi) / 2.0  # in ideal image coordinates
    for drow in (-1, 0):
        r = rows + drow
        share[r, cols] = np.clip(vv[r, cols] + 0.5 - edge, 0.0, 1.0)
    return share

