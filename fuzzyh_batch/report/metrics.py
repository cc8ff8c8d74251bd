"""The numbers of a report: accuracy against truth, distributions, disagreement.

Definitions (e = estimate - true distance, over matched pairs where the estimator gave a
number; p = 100 e / true distance):

- MAE = mean |e|, RMSE = sqrt(mean e^2), bias = mean e, max/min abs = max/min |e|; the same
  on p for the per-cent figures;
- recall = matched true objects / true objects; precision = matched detections / detections.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import combinations
from typing import Sequence

import numpy as np

from fuzzyh_batch.report.data import Table
from fuzzyh_batch.report.matching import Matches

DEFAULT_BANDS = (0.0, 200.0, 400.0, 600.0, 800.0, 1000.0)


def band_label(lo: float, hi: float) -> str:
    return f"{lo:g}-{hi:g} m"


@dataclass
class ErrorStats:
    n: int
    mae: float
    rmse: float
    bias: float
    max_abs: float
    min_abs: float
    mae_pct: float
    rmse_pct: float
    bias_pct: float
    max_abs_pct: float
    min_abs_pct: float

    @classmethod
    def of(cls, estimate: np.ndarray, true: np.ndarray) -> "ErrorStats":
        ok = np.isfinite(estimate) & np.isfinite(true) & (true > 0)
        if not ok.any():
            return cls(0, *([math.nan] * 10))
        e = estimate[ok] - true[ok]
        p = 100.0 * e / true[ok]
        ae, ap = np.abs(e), np.abs(p)
        return cls(
            int(ok.sum()),
            float(ae.mean()), float(np.sqrt((e**2).mean())), float(e.mean()), float(ae.max()), float(ae.min()),
            float(ap.mean()), float(np.sqrt((p**2).mean())), float(p.mean()), float(ap.max()), float(ap.min()),
        )  # fmt: skip


class Rates:
    """Recall and precision of a dataclass with ``matched``, ``truth_count`` and (for
    precision) ``detection_count``."""

    @property
    def recall(self) -> float:
        return self.matched / self.truth_count if self.truth_count else math.nan

    @property
    def precision(self) -> float:
        return self.matched / self.detection_count if self.detection_count else math.nan


@dataclass
class BandAccuracy(Rates):
    lo: float
    hi: float
    truth_count: int
    matched: int
    errors: dict[str, ErrorStats]

    @property
    def label(self) -> str:
        return band_label(self.lo, self.hi)


@dataclass
class Accuracy(Rates):
    truth_count: int
    detection_count: int
    matched: int
    matched_by_foot: int
    errors: dict[str, ErrorStats]  # all distances
    bands: list[BandAccuracy]
    matched_feet_hidden: int = 0  # matches left out of the distance errors: feet hidden by a nearer object


def accuracy(detections: Table, truth: Table, matches: Matches, bands: Sequence[float] = DEFAULT_BANDS) -> Accuracy:
    """Recall and precision over every match; distance errors over the measurable ones (not the
    pairs whose true feet are hidden by a nearer object)."""
    true_d = truth.distance_m[matches.truth]
    measurable = matches.measurable
    est = {e: detections.distances[e][matches.detection] for e in detections.estimators}
    errors = {e: ErrorStats.of(est[e][measurable], true_d[measurable]) for e in detections.estimators}
    rows = []
    for lo, hi in zip(bands[:-1], bands[1:]):
        in_band = (true_d >= lo) & (true_d < hi)
        truth_in_band = int(((truth.distance_m >= lo) & (truth.distance_m < hi)).sum())
        use = in_band & measurable
        band_errors = {e: ErrorStats.of(est[e][use], true_d[use]) for e in detections.estimators}
        rows.append(BandAccuracy(float(lo), float(hi), truth_in_band, int(in_band.sum()), band_errors))
    return Accuracy(
        len(truth), len(detections), len(matches), int(matches.by_foot.sum()), errors, rows,
        int((~measurable).sum()),
    )  # fmt: skip


@dataclass
class RecordingAccuracy(Rates):
    recording: str
    truth_count: int
    detection_count: int
    matched: int
    errors: dict[str, ErrorStats]


def per_recording(detections: Table, truth: Table, matches: Matches, recordings: Sequence[str]) -> list[RecordingAccuracy]:
    """Detection and distance accuracy of each recording (a trip's recordings may differ:
    weather, camera, track)."""
    pair_recording = truth.recording[matches.truth]
    measurable = matches.measurable
    true_d = truth.distance_m[matches.truth]
    out = []
    for rec in recordings:
        sel = pair_recording == rec
        use = sel & measurable
        errors = {
            e: ErrorStats.of(detections.distances[e][matches.detection][use], true_d[use]) for e in detections.estimators
        }
        out.append(
            RecordingAccuracy(
                rec, int((truth.recording == rec).sum()), int((detections.recording == rec).sum()), int(sel.sum()), errors
            )
        )
    return out


@dataclass
class Distribution:
    """One estimator's distances over all detections."""

    rows: int
    valid: int
    mean: float
    minimum: float
    p05: float
    median: float
    p95: float
    maximum: float
    band_counts: dict[str, int] = field(default_factory=dict)  # by the estimate itself


def distribution(values: np.ndarray, bands: Sequence[float] = DEFAULT_BANDS) -> Distribution:
    ok = values[np.isfinite(values)]
    counts = {band_label(lo, hi): int(((ok >= lo) & (ok < hi)).sum()) for lo, hi in zip(bands[:-1], bands[1:])}
    if not len(ok):
        return Distribution(len(values), 0, *([math.nan] * 6), band_counts=counts)
    p05, median, p95 = np.percentile(ok, (5, 50, 95))
    return Distribution(
        len(values), len(ok), float(ok.mean()), float(ok.min()), float(p05), float(median), float(p95),
        float(ok.max()), counts,
    )  # fmt: skip


@dataclass
class Disagreement:
    """How two estimators differ on the same detections (d = a - b where both gave a number;
    relative = |d| / mean(a, b))."""

    a: str
    b: str
    n: int
    mean_diff: float
    mean_abs_diff: float
    median_abs_diff: float
    max_abs_diff: float
    mean_rel_pct: float


def disagreements(detections: Table) -> list[Disagreement]:
    out = []
    for a, b in combinations(detections.estimators, 2):
        va, vb = detections.distances[a], detections.distances[b]
        ok = np.isfinite(va) & np.isfinite(vb)
        if not ok.any():
            out.append(Disagreement(a, b, 0, *([math.nan] * 5)))
            continue
        d = va[ok] - vb[ok]
        mid = 0.5 * (va[ok] + vb[ok])
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(mid > 0, 100.0 * np.abs(d) / mid, np.nan)
        out.append(
            Disagreement(
                a, b, int(ok.sum()), float(d.mean()), float(np.abs(d).mean()), float(np.median(np.abs(d))),
                float(np.abs(d).max()), float(np.nanmean(rel)) if np.isfinite(rel).any() else math.nan,
            )
        )  # fmt: skip
    return out
