"""A small track renderer of our own: anti-aliased rails on a noisy thermal-like ground.

Independent of the scenario generator, so that the rail finders' unit tests do not depend
on it, and so that polarity, bit depth and noise can be varied freely. Camera: pinhole with a
long lens (f = 6000 px, 5.3 m above the rails, horizon at row 121.5), like the paper's site;
track x(y) = x0 + curvature * y^2 on flat ground.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pytest

from fuzzyh_batch.types import Frame, Rails

W, H = 640, 480
FOCAL = 6000.0
CAM_HEIGHT = 5.3
V_HORIZON = 121.5
U0 = 320.0
GAUGE = 1.435
RAIL_WIDTH = 0.072
PERSON_WARMER = 60.0


@dataclass
class Scene:
    curvature: float = 0.0  # 1 / (2 R), 1/m
    lateral_m: float = 0.0  # camera offset from the track centre, m
    yaw_px: float = 0.0  # horizontal image shift, px
    contrast: float = 6.0  # rail minus ground, counts (negative: cold rails)
    noise: float = 1.5  # counts
    ground: float = 100.0
    max_distance_m: float = 3000.0  # rails end here (e.g. a tunnel mouth, the end of the view)
    seed: int = 0
    dtype: type = np.uint8
    gain: float = 1.0  # counts per unit of the 8-bit scale (16-bit cameras have many counts)
    # People standing on the ground, (distance m, lateral m of their centre), 0.5 m wide,
    # 1.8 m tall, PERSON_WARMER counts warmer than the ground: they hide what is behind them.
    people: tuple[tuple[float, float], ...] = ()

    def rail_u(self, v: np.ndarray, side: float) -> np.ndarray:
        y = FOCAL * CAM_HEIGHT / (v - V_HORIZON)
        x = side * GAUGE / 2 - self.lateral_m + self.curvature * y * y
        return U0 + self.yaw_px + FOCAL * x / y

    @staticmethod
    def row_of(distance_m: float) -> float:
        """The image row of the track at a distance (flat ground)."""
        return V_HORIZON + FOCAL * CAM_HEIGHT / distance_m

    @staticmethod
    def distance_at(v):
        """The distance of the track at image rows v (flat ground)."""
        return FOCAL * CAM_HEIGHT / (np.asarray(v, dtype=np.float64) - V_HORIZON)

    def truth(self) -> Rails:
        v_top = V_HORIZON + FOCAL * CAM_HEIGHT / self.max_distance_m
        v = np.linspace(np.ceil(v_top), H - 1, 200)
        return Rails(np.stack([self.rail_u(v, -1), v], 1), np.stack([self.rail_u(v, 1), v], 1))

    def image(self) -> np.ndarray:
        rng = np.random.default_rng(self.seed)
        sub = 4
        vs = (np.arange(H * sub) + 0.5) / sub - 0.5
        j = np.arange(W)[None, :]
        img = np.zeros((H * sub, W))
        rows = vs > V_HORIZON + FOCAL * CAM_HEIGHT / self.max_distance_m
        vv = vs[rows]
        y = FOCAL * CAM_HEIGHT / (vv - V_HORIZON)
        width = FOCAL * RAIL_WIDTH / y
        for side in (-1.0, 1.0):
            c = self.rail_u(vv, side)[:, None]
            a, b = c - width[:, None] / 2, c + width[:, None] / 2
            img[rows] += np.clip(np.minimum(j + 0.5, b) - np.maximum(j - 0.5, a), 0, None)
        img = img.reshape(H, sub, W).mean(axis=1)
        img = cv2.GaussianBlur(img, (0, 0), 0.5)
        ground = self.ground + 8.0 * (np.arange(H)[:, None] / H) + cv2.GaussianBlur(rng.normal(0, 3.0, (H, W)), (0, 0), 3)
        out = ground + self.contrast * img + rng.normal(0, self.noise, (H, W))
        for distance, lateral in self.people:
            feet = self.row_of(distance)
            u0, u1 = (U0 + self.yaw_px + FOCAL * (lateral + np.array([-0.25, 0.25]) - self.lateral_m) / distance)
            rows = (np.arange(H) <= feet) & (np.arange(H) >= feet - FOCAL * 1.8 / distance)
            out[np.ix_(rows, (j[0] >= u0) & (j[0] <= u1))] += PERSON_WARMER
        out = out * self.gain
        info = np.iinfo(self.dtype)
        return np.clip(np.rint(out), info.min, info.max).astype(self.dtype)

    def frame(self, index: int = 0) -> Frame:
        return Frame("fixture", index, index * 16_666_667, self.image())


@pytest.fixture
def scene_factory():
    return Scene


def rail_errors(found: Rails, truth: Rails, min_gauge_px: float = 4.0) -> tuple[float, float, float]:
    """(mean |u error| over both rails, fraction of truth rows with gauge >= min_gauge_px that
    are reported, rows reported above the truth's top)."""
    v = np.arange(np.ceil(truth.top_row), np.floor(truth.bottom_row) + 1)
    tl, tr = truth.u_at(v)
    rows = (tr - tl) >= min_gauge_px
    fl, fr = found.u_at(v[rows])
    err = np.concatenate([np.abs(fl - tl[rows]), np.abs(fr - tr[rows])])
    covered = np.isfinite(err).mean()
    mean_err = float(np.nanmean(err)) if np.isfinite(err).any() else float("inf")
    above = max(0.0, truth.top_row - found.top_row)
    return mean_err, float(covered), above


@pytest.fixture
def errors_of():
    return rail_errors


@dataclass
class ScenarioScore:
    """How a rail finder did on frames of a synthetic scenario."""

    frames: int
    found: int  # frames where both rails were reported
    frame_errors: list[float]  # mean |u error| per frame, px, rows with true gauge >= 4 px
    row_error_max: float  # worst row of the mean |u error| over frames, px
    coverage: float  # fraction of the true rows (gauge >= 4 px) reported, over all frames
    above_max: float  # most rows reported above the true top of the rails

    @property
    def found_fraction(self) -> float:
        return self.found / self.frames


def score_scenario(finder, renderer, indices, frame_of=None) -> ScenarioScore:
    """Run ``finder`` on the frames ``indices`` in order (it may keep state between them) and
    compare with the renderer's exact rails. ``frame_of`` may alter each frame."""
    indices = list(indices)
    h = renderer.image_size[1]
    row_sum, row_n = np.zeros(h), np.zeros(h)
    found, errors, covered, total, above = 0, [], 0, 0, 0.0
    for i in indices:
        frame = renderer.frame(i)
        if frame_of is not None:
            frame = frame_of(frame)
        got = finder.find(frame)
        got = got.found() if got is not None else None  # measured on the found rows only
        truth = renderer.rails(i)
        v = np.arange(np.ceil(truth.top_row), np.floor(truth.bottom_row) + 1)
        tl, tr = truth.u_at(v)
        v = v[(tr - tl) >= 4.0]
        tl, tr = truth.u_at(v)
        total += 2 * len(v)
        if got is None:
            continue
        found += 1
        gl, gr = got.u_at(v)
        err = np.abs(np.stack([gl - tl, gr - tr]))
        ok = np.isfinite(err)
        covered += int(ok.sum())
        errors.append(float(err[ok].mean()) if ok.any() else float("nan"))
        rows = v.astype(np.int64)
        for side in range(2):
            np.add.at(row_sum, rows[ok[side]], err[side][ok[side]])
            np.add.at(row_n, rows[ok[side]], 1)
        above = max(above, truth.top_row - got.top_row)
    with np.errstate(invalid="ignore"):
        row_mean = row_sum / row_n
    return ScenarioScore(
        frames=len(indices),
        found=found,
        frame_errors=errors,
        row_error_max=float(np.nanmax(row_mean)) if row_n.any() else float("inf"),
        coverage=covered / max(total, 1),
        above_max=above,
    )


@pytest.fixture
def score():
    return score_scenario
