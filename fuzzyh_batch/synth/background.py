"""The static scene (sky, terrain, ballast, sleepers, rails) as an ideal pinhole image of
apparent temperatures, with analytic anti-aliasing.

Every pixel's ray meets the track surface at track coordinates (l, s). Over the pixel's square
footprint, l and s vary linearly (Jacobian from neighbouring pixels), so the share of the pixel
covered by a stripe (a rail: l in [g/2 - w/2, g/2 + w/2]; sleepers: a periodic pattern in s) is
the integral of the stripe over a trapezoid distribution, in closed form. Thin far rails thus get
their true sub-pixel coverage instead of being rounded to whole pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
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


BALLAST_WAVELENGTHS = (0.7, 1.1, 1.7)
SLEEPER_PHASES = 60  # sleeper coverage tabulated every spacing / 60 (1 cm) of shift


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

    def quadratures(self, l, s, dl_du, dl_dv, ds_du, ds_dv) -> np.ndarray:
        """(C_1..C_n, S_1..S_n) stacked, (2 waves, ...): the texture of the scene shifted by x
        along the track is ``sum_k C_k cos(b_k x) - S_k sin(b_k x)`` with ``b =
        self.shift_rates`` (each wave is a cosine whose phase grows linearly along the track)."""
        w = 2 * np.pi
        c, q = [], []
        for fl, fs, ph, amp in zip(self.fl, self.fs, self.phase, self.amp):
            gu = w * (fl * dl_du + fs * ds_du)
            gv = w * (fl * dl_dv + fs * ds_dv)
            damp = amp * np.exp(-(gu * gu + gv * gv) / 24.0)
            phase = w * (fl * l + fs * s) + ph
            c.append(damp * np.cos(phase))
            q.append(damp * np.sin(phase))
        return np.array(c + q, dtype=np.float32)

    @property
    def shift_rates(self) -> np.ndarray:
        return 2 * np.pi * self.fs

    def shifted(self, quadratures: np.ndarray, shift: float) -> np.ndarray:
        """The texture from :meth:`quadratures`, the scene shifted ``shift`` metres along the track."""
        b = self.shift_rates * shift
        weights = np.concatenate([np.cos(b), -np.sin(b)]).astype(np.float32)
        return np.tensordot(weights, quadratures, axes=1)


@dataclass(frozen=True)
class SurfaceView:
    """What one camera sees of the surface, per pixel of its ideal image: whether the centre ray
    hits the surface, the track coordinates (l, s) there and their derivatives along the image
    axes, the range, the sky behind and the share of each pixel below the horizon. Everything
    the shading needs that depends on the camera's pose relative to the track alone."""

    hit: np.ndarray
    l0: np.ndarray  # 0 where the ray misses
    s0: np.ndarray
    dl_du: np.ndarray
    dl_dv: np.ndarray
    ds_du: np.ndarray
    ds_dv: np.ndarray
    range_m: np.ndarray  # 0 where the ray misses
    sky: np.ndarray
    ground_share: np.ndarray


def surface_view(scenario: Scenario, camera: Camera, track: Track, origin: tuple[float, float], size: tuple[int, int]) -> SurfaceView:
    """The :class:`SurfaceView` of an ideal pinhole image of ``camera`` whose pixel (0, 0) is at
    ideal image point ``origin`` and which has ``size`` (width, height)."""
    width, height = size
    ox, oy = origin
    temps = scenario.scene.temperatures_c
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
    return SurfaceView(
        hit=hit,
        l0=np.where(hit, l, 0.0),
        s0=np.where(hit, s, 0.0),
        dl_du=_derivative(lf, 1),
        dl_dv=_derivative(lf, 0),
        ds_du=_derivative(sf, 1),
        ds_dv=_derivative(sf, 0),
        range_m=np.where(hit, t * ray_len, 0.0),
        sky=sky,
        ground_share=_horizon_share(camera, track, hit, uu, vv),
    )


def render_background(scenario: Scenario, camera: Camera, track: Track, origin: tuple[float, float], size: tuple[int, int]):
    """Apparent temperature (float32, degrees C) of each pixel of an ideal pinhole image of
    ``camera`` whose pixel (0, 0) is at ideal image point ``origin`` and which has ``size``
    (width, height)."""
    return shade(scenario, surface_view(scenario, camera, track, origin, size))


@dataclass(frozen=True)
class _Bed:
    """Where the track's materials lie across it (metres from the centre line)."""

    half_ballast: float
    half_sleeper: float
    rails: tuple[tuple[float, float], tuple[float, float]]
    widest: float

    @classmethod
    def of(cls, tm) -> "_Bed":
        half_g, half_w = tm.gauge_m / 2.0, tm.rail_width_m / 2.0
        half_b, half_s = tm.ballast_width_m / 2.0, tm.sleepers.length_m / 2.0
        rails = ((-half_g - half_w, -half_g + half_w), (half_g - half_w, half_g + half_w))
        return cls(half_b, half_s, rails, max(half_b, half_s, half_g + half_w))


def _sleeper_coverage(tm, sn, su, sv):
    sl = tm.sleepers
    return trapezoid_coverage(
        sn, su, sv, _periodic_antiderivative2, period=sl.spacing_m, width=sl.width_m, phase=(sl.spacing_m - sl.width_m) / 2.0
    )


def _track_bed(temps, bed, ballast_l, ballast_tex, track_s, sleeper_l, sleeper_s, rails_l):
    """Surface temperatures on the track bed's pixels: the terrain's, then the ballast, the
    sleepers and the rails over it, each by the share of the pixel it covers."""
    bed = bed + ballast_l * track_s * (temps.ballast + ballast_tex - bed)
    bed = bed + sleeper_l * sleeper_s * track_s * (temps.sleepers - bed)
    return bed + np.clip(rails_l, 0, 1) * track_s * (temps.rails - bed)


def shade(scenario: Scenario, view: SurfaceView) -> np.ndarray:
    """Apparent temperature (float32, degrees C) of each pixel of a :class:`SurfaceView`."""
    temps = scenario.scene.temperatures_c
    tm = scenario.track
    rng = np.random.default_rng([scenario.seed, 11])
    hit, l0, s0 = view.hit, view.l0, view.s0
    dl_du, dl_dv, ds_du, ds_dv = view.dl_du, view.dl_dv, view.ds_du, view.ds_dv

    value = temps.ground + TextureWaves(rng, scenario.scene.ground_texture_k)(l0, s0, dl_du, dl_dv, ds_du, ds_dv)
    ballast_tex = TextureWaves(rng, 0.3 * scenario.scene.ground_texture_k, wavelengths=BALLAST_WAVELENGTHS)

    # the track's materials, only on the pixels whose footprint can reach the track bed
    layout = _Bed.of(tm)
    reach_l = np.abs(dl_du) + np.abs(dl_dv)
    reach_s = np.abs(ds_du) + np.abs(ds_dv)
    near = np.nonzero(hit & (np.abs(l0) - reach_l < layout.widest) & (s0 - reach_s < tm.visible_length_m))
    ln, sn = l0[near], s0[near]
    lu, lv, su, sv = dl_du[near], dl_dv[near], ds_du[near], ds_dv[near]

    def cov_l(lo, hi):
        return trapezoid_coverage(ln, lu, lv, _interval_antiderivative2, lo=lo, hi=hi)

    track_s = trapezoid_coverage(sn, su, sv, _interval_antiderivative2, lo=-50.0, hi=tm.visible_length_m)
    (a0, a1), (b0, b1) = layout.rails
    value[near] = _track_bed(
        temps, value[near], cov_l(-layout.half_ballast, layout.half_ballast), ballast_tex(ln, sn, lu, lv, su, sv), track_s,
        cov_l(-layout.half_sleeper, layout.half_sleeper), _sleeper_coverage(tm, sn, su, sv), cov_l(a0, a1) + cov_l(b0, b1),
    )  # fmt: skip

    # atmosphere: distant surface fades towards the air temperature
    tau = np.exp(-view.range_m / scenario.scene.attenuation_length_m)
    value = value * tau + temps.atmosphere * (1.0 - tau)

    sky = view.sky
    # the share of ground in a pixel whose centre misses: take the surface value just below
    below = _fill_down(np.where(hit, value, np.nan))
    surface = np.where(hit, value, below)
    surface = np.where(np.isfinite(surface), surface, sky)
    out = view.ground_share * surface + (1.0 - view.ground_share) * sky
    return out.astype(np.float32)


class ShiftingShader:
    """Shades one :class:`SurfaceView` with the scene shifted along the track by any distance:
    what a camera sees after moving that far along a track that looks the same from everywhere
    (straight or one curve, one gradient). What does not depend on the shift is computed once:
    the rails' and the bed's coverage across the track, the atmosphere, the horizon pixels, and
    each texture wave as a pair of quadratures (a wave shifted along the track is a cosine of
    shifted phase), and the sleepers' coverage at SLEEPER_PHASES shifts over one sleeper
    spacing, each the first time it is needed (the pattern repeats; between two of them it is
    interpolated linearly: 1 cm apart, a sleeper edge moves by a hundredth of a pixel). A call
    costs the track end's coverage, the textures' sums, the sleepers' interpolation and the
    compositing, in float32. With ``tabulate`` False (a view shaded once) the textures and the
    sleepers are computed for the shift asked instead. Either way a shift always gives the
    same pixels, whatever was shaded before."""

    def __init__(self, scenario: Scenario, view: SurfaceView, tabulate: bool = True):
        self.temps = scenario.scene.temperatures_c
        tm = self.track_model = scenario.track
        rng = np.random.default_rng([scenario.seed, 11])
        self.waves = TextureWaves(rng, scenario.scene.ground_texture_k)
        self.ballast_waves = TextureWaves(rng, 0.3 * scenario.scene.ground_texture_k, wavelengths=BALLAST_WAVELENGTHS)
        self.hit = hit = view.hit
        self.view = view
        layout = _Bed.of(tm)
        reach_l = np.abs(view.dl_du) + np.abs(view.dl_dv)
        # every pixel that may reach the bed wherever the track ends (its end's coverage says where)
        self.near = near = np.nonzero(hit & (np.abs(view.l0) - reach_l < layout.widest))
        self.s_near, self.su, self.sv = view.s0[near], view.ds_du[near], view.ds_dv[near]
        self.reach_s = np.abs(self.su) + np.abs(self.sv)
        planes = (view.l0, view.s0, view.dl_du, view.dl_dv, view.ds_du, view.ds_dv)
        ln, lu, lv = view.l0[near], view.dl_du[near], view.dl_dv[near]

        def cov_l(lo, hi):
            return trapezoid_coverage(ln, lu, lv, _interval_antiderivative2, lo=lo, hi=hi)

        (a0, a1), (b0, b1) = layout.rails
        self.ballast_l = cov_l(-layout.half_ballast, layout.half_ballast)
        self.sleeper_l = cov_l(-layout.half_sleeper, layout.half_sleeper)
        self.rails_l = cov_l(a0, a1) + cov_l(b0, b1)
        # the sleepers only where their coverage across the track is not nil
        self.on_sleepers = np.flatnonzero(self.sleeper_l > 0)
        self.spacing = tm.sleepers.spacing_m
        self.sleeper_phases: dict[int, np.ndarray] | None = {} if tabulate else None  # phase -> coverage
        self.planes, self.near_planes = planes, tuple(p[near] for p in planes)
        # shaded many times: each texture wave as its quadratures; once: the waves themselves
        self.ballast_quadratures = self.ballast_waves.quadratures(*self.near_planes) if tabulate else None
        self.quadratures = self.waves.quadratures(*planes) if tabulate else None
        self.attenuation_m = scenario.scene.attenuation_length_m
        self._rail_band = None
        tau = np.exp(-view.range_m / scenario.scene.attenuation_length_m)
        self.tau = tau.astype(np.float32)
        self.haze = (self.temps.atmosphere * (1.0 - tau)).astype(np.float32)
        self.sky = view.sky.astype(np.float32)
        self.ground_share = view.ground_share.astype(np.float32)
        self.sky_part = ((1.0 - view.ground_share) * view.sky).astype(np.float32)
        # pixels whose centre misses but that are partly ground: the first hit below them
        self.edge, self.edge_source = _edge_sources(hit, view.ground_share)

    def __call__(self, s_shift: float, rails: bool = True) -> np.ndarray:
        """The canvas with the scene shifted by ``s_shift`` metres; with ``rails`` False
        without the rails (for :meth:`add_rails` after a warp)."""
        temps, tm, near = self.temps, self.track_model, self.near
        value = self._texture(self.waves, self.quadratures, self.planes, s_shift)
        value += np.float32(temps.ground)
        ballast_tex = self._texture(self.ballast_waves, self.ballast_quadratures, self.near_planes, s_shift)
        sn = self.s_near + s_shift
        value[near] = _track_bed(
            temps, value[near], self.ballast_l, ballast_tex, self._track_coverage(sn, tm.visible_length_m),
            self.sleeper_l, self._sleepers(s_shift), self.rails_l if rails else 0.0,
        )  # fmt: skip
        value *= self.tau
        value += self.haze
        surface = np.where(self.hit, value, self.sky)
        surface.flat[self.edge] = value.flat[self.edge_source]
        surface *= self.ground_share
        surface += self.sky_part
        return surface

    def add_rails(self, image: np.ndarray, to_canvas: np.ndarray, s_shift: float) -> np.ndarray:
        """Draw the rails into ``image``, a picture whose pixel q sees what the view's pixel at
        ``to_canvas @ q`` sees (a warp of the canvas for the camera's vibration): at each pixel
        near the rails, the track coordinates and footprint are interpolated from the view at
        that point and the rails' coverage computed there, exactly as for an unwarped view.
        (Warping drawn rails instead would resample their sub-pixel edges, and a rail's edges
        then move by a few hundredths of a pixel with the warp's phase: more than the finders'
        precision, and more than a real camera's optics do.)"""
        if self._rail_band is None:
            self._rail_band = self._band()
        h, w = image.shape
        band = cv2.warpPerspective(self._rail_band, to_canvas, (w, h), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP)
        rows, cols = np.nonzero(cv2.dilate(band, np.ones((3, 3), np.uint8)))
        if not len(rows):
            return image
        q = np.stack([cols, rows, np.ones_like(rows)]).astype(np.float64)
        p = to_canvas @ q
        x, y = p[0] / p[2], p[1] / p[2]
        v = self.view
        inside = (x >= 0) & (y >= 0) & (x <= v.hit.shape[1] - 1.001) & (y <= v.hit.shape[0] - 1.001)
        rows, cols, x, y = rows[inside], cols[inside], x[inside], y[inside]
        j, i = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
        fx, fy = x - j, y - i
        corners = ((i, j), (i, j + 1), (i + 1, j), (i + 1, j + 1))
        weights = ((1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy)
        ok = np.logical_and.reduce([v.hit[a, b] for a, b in corners])
        rows, cols = rows[ok], cols[ok]

        def at(plane):
            return sum(wt[ok] * plane[a[ok], b[ok]] for wt, (a, b) in zip(weights, corners))

        ln, lu, lv = at(v.l0), at(v.dl_du), at(v.dl_dv)
        sn, su, sv = at(v.s0) + s_shift, at(v.ds_du), at(v.ds_dv)
        (a0, a1), (b0, b1) = _Bed.of(self.track_model).rails
        cover = trapezoid_coverage(ln, lu, lv, _interval_antiderivative2, lo=a0, hi=a1)
        cover += trapezoid_coverage(ln, lu, lv, _interval_antiderivative2, lo=b0, hi=b1)
        end = self.track_model.visible_length_m
        cover = np.clip(cover, 0, 1) * trapezoid_coverage(sn, su, sv, _interval_antiderivative2, lo=-50.0, hi=end)
        tau = np.exp(-at(v.range_m) / self.attenuation_m)
        # the bed's apparent temperature there becomes the rails' by their share of the pixel
        target = tau * self.temps.rails + self.temps.atmosphere * (1.0 - tau)
        seen = image[rows, cols]
        image[rows, cols] = seen + cover * (target - seen)
        return image

    def _band(self) -> np.ndarray:
        """uint8 mask of the view's pixels whose footprint reaches a rail (a margin of a pixel
        beyond), where the track's surface fills the pixel."""
        v = self.view
        half_g, half_w = self.track_model.gauge_m / 2.0, self.track_model.rail_width_m / 2.0
        reach = 2.0 * (np.abs(v.dl_du) + np.abs(v.dl_dv))
        band = v.hit & (v.ground_share >= 1.0) & (np.abs(np.abs(v.l0) - half_g) < half_w + reach)
        return band.astype(np.uint8)

    @staticmethod
    def _texture(waves: "TextureWaves", quadratures, planes, s_shift: float) -> np.ndarray:
        if quadratures is not None:
            return waves.shifted(quadratures, s_shift)
        l, s, *derivatives = planes
        return waves(l, s + s_shift, *derivatives).astype(np.float32)

    def _sleepers(self, s_shift: float) -> np.ndarray:
        """Share of each bed pixel covered by sleepers, the scene shifted by ``s_shift``."""
        k = self.on_sleepers
        out = np.zeros(len(self.s_near), dtype=np.float32)
        if self.sleeper_phases is None:
            out[k] = _sleeper_coverage(self.track_model, self.s_near[k] + s_shift, self.su[k], self.sv[k])
            return out
        x = (s_shift % self.spacing) / self.spacing * SLEEPER_PHASES
        i = min(int(x), SLEEPER_PHASES - 1)
        f = np.float32(x - i)
        a, b = self._sleeper_phase(i), self._sleeper_phase(i + 1)
        out[k] = a + f * (b - a)
        return out

    def _sleeper_phase(self, i: int) -> np.ndarray:
        """Sleeper coverage with the scene shifted by i / SLEEPER_PHASES of a spacing."""
        got = self.sleeper_phases.get(i % SLEEPER_PHASES)
        if got is None:
            k, x = self.on_sleepers, (i % SLEEPER_PHASES) * self.spacing / SLEEPER_PHASES
            got = _sleeper_coverage(self.track_model, self.s_near[k] + x, self.su[k], self.sv[k]).astype(np.float32)
            self.sleeper_phases[i % SLEEPER_PHASES] = got
        return got

    def _track_coverage(self, sn: np.ndarray, end: float) -> np.ndarray:
        """Share of each bed pixel on the track (from 50 m behind to its end): 1 or 0 but
        where a pixel's footprint reaches an end."""
        lo, hi = sn - self.reach_s, sn + self.reach_s
        out = ((lo > -50.0) & (hi < end)).astype(np.float64)
        partial = np.flatnonzero(~((hi <= -50.0) | (lo >= end)) & (out == 0.0))
        out[partial] = trapezoid_coverage(
            sn[partial], self.su[partial], self.sv[partial], _interval_antiderivative2, lo=-50.0, hi=end
        )
        return out


def _edge_sources(hit: np.ndarray, ground_share: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices of the pixels that miss but are partly ground, and of the first hit pixel
    below each (what :func:`_fill_down` takes); pixels with no hit below are left out."""
    h, w = hit.shape
    below = np.full(w, -1, dtype=np.int64)  # per column: the nearest hit row at or below
    first_hit = np.empty((h, w), dtype=np.int64)
    for i in range(h - 1, -1, -1):
        below = np.where(hit[i], i, below)
        first_hit[i] = below
    edge = np.flatnonzero(~hit & (ground_share > 0) & (first_hit >= 0))
    rows = first_hit.flat[edge]
    return edge, rows * w + edge % w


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

