"""The report's figures, as PNG files (matplotlib's object API with the Agg canvas: no
display, no global pyplot state)."""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from fuzzyh_batch.report.data import Table
from fuzzyh_batch.report.tracking import raw_and_smoothed
from fuzzyh_batch.report.matching import Matches

DPI = 100


@dataclass
class Plot:
    title: str
    path: Path


def safe_name(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "x"


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    return path


def estimate_vs_truth(detections: Table, truth: Table, matches: Matches, out: Path) -> list[Plot]:
    plots = []
    true_d = truth.distance_m[matches.truth]
    known = true_d[np.isfinite(true_d)]
    top = float(known.max()) * 1.1 if len(known) else 1000.0
    bottom = float(known.min()) * 0.85 if len(known) else 0.0  # zoom on the range the run covers
    for name in detections.estimators:
        est = detections.distances[name][matches.detection]
        fig = Figure(figsize=(5.5, 5))
        ax = fig.add_subplot()
        ax.scatter(true_d, est, s=6, alpha=0.5, label="matched detections")
        line = np.array([bottom, top])
        ax.plot(line, line, "k-", lw=1, label="estimate = truth")
        for k, style in ((0.05, "--"), (0.10, ":")):
            ax.plot(line, line * (1 + k), "k" + style, lw=0.8, label=f"±{k:.0%}")
            ax.plot(line, line * (1 - k), "k" + style, lw=0.8)
        ax.set(xlim=(bottom, top), ylim=(bottom, top), xlabel="true distance (m)", ylabel=f"{name} estimate (m)", title=f"{name}: estimate against truth")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
        path = _save(fig, out / f"estimate_vs_truth_{safe_name(name)}.png")
        plots.append(Plot(f"{name}: estimate against truth", path))
    return plots


def error_vs_distance(detections: Table, truth: Table, matches: Matches, bands: Sequence[float], out: Path) -> Plot:
    true_d = truth.distance_m[matches.truth]
    fig = Figure(figsize=(8, 4.5))
    ax = fig.add_subplot()
    centres = 0.5 * (np.asarray(bands[:-1]) + np.asarray(bands[1:]))
    for k, name in enumerate(detections.estimators):
        est = detections.distances[name][matches.detection]
        with np.errstate(divide="ignore", invalid="ignore"):
            pct = 100.0 * (est - true_d) / true_d
        colour = f"C{k % 10}"
        ax.scatter(true_d, pct, s=4, alpha=0.3, color=colour)
        means = []
        for lo, hi in zip(bands[:-1], bands[1:]):
            sel = (true_d >= lo) & (true_d < hi) & np.isfinite(pct)
            means.append(float(pct[sel].mean()) if sel.any() else np.nan)
        ax.plot(centres, means, "o-", color=colour, label=f"{name} (band mean)")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set(xlabel="true distance (m)", ylabel="error (% of true distance)", title="Distance error against distance")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return Plot("Error against distance", _save(fig, out / "error_vs_distance.png"))


def distance_histogram(detections: Table, bands: Sequence[float], out: Path) -> Plot:
    fig = Figure(figsize=(8, 4.5))
    ax = fig.add_subplot()
    bins = np.linspace(bands[0], bands[-1], 41)
    for k, name in enumerate(detections.estimators):
        values = detections.distances[name]
        ax.hist(values[np.isfinite(values)], bins=bins, histtype="step", lw=1.5, color=f"C{k % 10}", label=name)
    ax.set(xlabel="estimated distance (m)", ylabel="detections", title="Distribution of estimated distances")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return Plot("Distribution of distances", _save(fig, out / "distance_histogram.png"))


def distance_over_time(
    detections: Table, truth: Table | None, matches: Matches | None, out: Path, max_objects: int = 6
) -> list[Plot]:
    """Per recording, the distance of its most seen objects over time: one panel per object
    (true objects when there is truth, with the estimates of the detections matched to them;
    else the run's objects), one line per estimator."""
    plots = []
    for recording in dict.fromkeys(detections.recording.tolist()):
        in_rec = detections.recording == recording
        t0 = float(np.nanmin(detections.timestamp_s[in_rec]))
        if truth is not None and matches is not None:
            t_rows = np.nonzero(truth.recording == recording)[0]
            if len(t_rows):
                t0 = min(t0, float(np.nanmin(truth.timestamp_s[t_rows])))
            det_of_truth = dict(zip(matches.truth.tolist(), matches.detection.tolist()))
            objects = [o for o, _ in Counter(truth.object[t_rows].tolist()).most_common(max_objects)]
        else:
            objects = [o for o, _ in Counter(detections.object[in_rec].tolist()).most_common(max_objects)]
        if not objects:
            continue
        fig = Figure(figsize=(8, 2.2 * len(objects) + 0.6))
        axes = [fig.add_subplot(len(objects), 1, i + 1) for i in range(len(objects))]
        for ax, obj in zip(axes, objects):
            if truth is not None and matches is not None:
                rows = t_rows[truth.object[t_rows] == obj]
                rows = rows[np.argsort(truth.timestamp_s[rows])]
                ax.plot(truth.timestamp_s[rows] - t0, truth.distance_m[rows], "k--", lw=1.2, label="truth")
                pairs = [(r, det_of_truth[r]) for r in rows.tolist() if r in det_of_truth]
                times = np.array([truth.timestamp_s[r] for r, _ in pairs]) - t0
                dets = np.array([d for _, d in pairs], dtype=np.int64)
                title = f"{recording}: true object {obj}"
            else:
                dets = np.nonzero(in_rec & (detections.object == obj))[0]
                dets = dets[np.argsort(detections.timestamp_s[dets])]
                times = detections.timestamp_s[dets] - t0
                title = f"{recording}: object {obj}"
            for k, name in enumerate(detections.estimators):
                if len(dets):
                    ax.plot(times, detections.distances[name][dets], ".-", ms=3, lw=0.8, color=f"C{k % 10}", label=name)
            ax.set(title=title, ylabel="distance (m)")
            ax.grid(alpha=0.3)
        axes[-1].set_xlabel("time since the recording's first frame (s)")
        axes[0].legend(fontsize=8, ncol=4)
        path = _save(fig, out / f"distance_over_time_{safe_name(str(recording))}.png")
        plots.append(Plot(f"{recording}: distance over time", path))
    return plots


def raw_vs_smoothed(detections: Table, truth: Table, matches: Matches, out: Path) -> Plot:
    """Per estimator with smoothed distances: the share of matched pairs whose error is within
    x % (cumulative), raw (dashed) against smoothed (solid)."""
    fig = Figure(figsize=(8, 4.5))
    ax = fig.add_subplot()
    top = 1.0
    for k, name in enumerate(detections.smoothed):
        raw, smoothed = raw_and_smoothed(detections, truth, matches, name)
        if not len(raw):
            continue
        colour = f"C{k % 10}"
        for values, style, what in ((raw, "--", "raw"), (smoothed, "-", "smoothed")):
            err = np.sort(values)
            share = np.arange(1, len(err) + 1) / len(err)
            ax.plot(err, share, style, color=colour, lw=1.4, label=f"{name} {what} (median {np.median(err):.2f} %)")
            top = max(top, float(np.percentile(err, 99)))
    ax.set(xlim=(0, top), ylim=(0, 1.01), xlabel="|error| (% of true distance)", ylabel="share of matched detections",
           title="Raw against smoothed distance errors")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    return Plot("Raw against smoothed distance errors", _save(fig, out / "raw_vs_smoothed.png"))
