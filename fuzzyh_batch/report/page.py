"""The review page: ``index.html`` in the report folder, one self-contained file.

Everything is inside the file: the crops as JPEG data URIs, the charts as Vega-Lite
specifications with their data, and the Vega, Vega-Lite and vega-embed libraries inline (they
ship with the package, see ``static/vega/README.md``); it opens from the file system with no
server and no network. It is rendered from a Jinja2 template with autoescaping on, so text
from the run's files (recording names, labels, paths, errors) is shown, never interpreted.
"""

from __future__ import annotations

import base64
import math
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import lru_cache
from datetime import datetime, timezone
from importlib import resources
from pathlib import Path
from typing import Any, Callable, TypeVar
from urllib.parse import quote, urlencode

import numpy as np

from fuzzyh_batch.errors import FuzzyhError
from fuzzyh_batch.report import charts
from fuzzyh_batch.report.crops import Crop, CropRequest, McapRails, cut_crops
from fuzzyh_batch.report.objects import MOMENTS, ClusterConfig, RecordingObjects, ReviewObject, review_objects
from fuzzyh_batch.report.render import detection_summary, fmt, pct, truth_tables
from fuzzyh_batch.writers.mcap_writer import LAYOUT_SUFFIX

T = TypeVar("T")
PAGE_NAME = "index.html"
TEMPLATE = "index.html.j2"
VEGA_SCRIPTS = ("vega.min.js", "vega-lite.min.js", "vega-embed.min.js")  # in load order
FOXGLOVE_VIEW = "https://app.foxglove.dev/~/view"


@dataclass(frozen=True)
class PageConfig:
    clusters: ClusterConfig = field(default_factory=ClusterConfig)
    # where the run's MCAP files can be fetched over HTTP(S) (e.g. the run folder on a file
    # server): then every time on the page is also a link that opens Foxglove there
    mcap_url: str | None = None


@dataclass
class PageResult:
    path: Path
    cards: int
    crops: int
    seconds: float
    notes: list[str]


def rfc3339(timestamp_ns: int) -> str:
    """A time as Foxglove's ``time`` URL parameter spells it (UTC, nanoseconds)."""
    sec, ns = divmod(int(timestamp_ns), 1_000_000_000)
    return datetime.fromtimestamp(sec, tz=timezone.utc).strftime("%Y-%m-%dT%H:%M:%S") + f".{ns:09d}Z"


def foxglove_url(mcap_url: str, timestamp_ns: int) -> str:
    """A Foxglove link that opens the MCAP at ``mcap_url`` at that time."""
    params = {"ds": "remote-file", "ds.url": mcap_url, "time": rfc3339(timestamp_ns)}
    return f"{FOXGLOVE_VIEW}?{urlencode(params)}"


@lru_cache(maxsize=None)
def _vega_scripts() -> str:
    folder = resources.files("fuzzyh_batch.report").joinpath("static", "vega")
    parts = []
    for name in VEGA_SCRIPTS:
        text = folder.joinpath(name).read_text(encoding="utf-8")
        if "</script" in text.lower():  # would end the inline <script> early
            raise FuzzyhError(f"{name}: cannot be inlined (contains </script)")
        parts.append(text)
    return "\n;\n".join(parts)


@lru_cache(maxsize=None)
def _environment():
    from jinja2 import Environment, PackageLoader, StrictUndefined, select_autoescape

    env = Environment(
        loader=PackageLoader("fuzzyh_batch.report", "templates"),
        autoescape=select_autoescape(["html", "j2"], default=True),
        undefined=StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters["m"] = lambda v: "-" if v is None or not math.isfinite(v) else f"{v:.0f} m"
    env.filters["num"] = fmt
    env.filters["pct"] = lambda v: "-" if v is None or not math.isfinite(v) else pct(v)
    return env


# --- the recordings: manifest entries, MCAP files, crops ------------------------------------


def _entries(manifest: dict) -> dict[str, dict]:
    entries = manifest.get("recordings")
    return {str(e.get("recording")): e for e in entries if isinstance(e, dict)} if isinstance(entries, list) else {}


def _output(entry: dict, run_dir: Path, name: str) -> Path | None:
    """The recording's output file of that name (in the run folder when the run was moved)."""
    for out in entry.get("outputs") or []:
        if isinstance(out, str) and Path(out).name == name:
            p = Path(out)
            return p if p.exists() else (run_dir / name if (run_dir / name).exists() else None)
    return None


def _mcap_of(entry: dict, run_dir: Path) -> Path | None:
    """The mcap writer's file of a recording (not the rosbag2 writer's ``_ros2.mcap``)."""
    return _output(entry, run_dir, f"{entry.get('recording')}.mcap")


def _rails_source(run_dir: Path, manifest: dict, mcap: Path | None):
    """A per-frame rails function for the crops: the MCAP's annotations, else the run's rail
    finder fed every frame; None when the run had no rails."""
    if mcap is not None:
        return McapRails(mcap)
    stage = (manifest.get("effective_pipeline") or {}).get("rails")
    if not stage:
        return None
    from fuzzyh_batch.pipeline.loader import build_stage

    finder = build_stage("rails", stage, where="rails", source=f"{run_dir / 'manifest.json'} (effective_pipeline)",
                         base_dir=run_dir, check_files=False).build()  # fmt: skip

    def find(frame):
        rails = finder.find(frame)
        return None if rails is None else [rails.left, rails.right]

    return find


def recording_crops(run_dir: Path, manifest: dict, recording: str, requests: list[CropRequest]) -> dict[tuple, Crop]:
    """The crops of one recording, read once with the run's reader (see :mod:`.crops`).
    Raises FuzzyhError (one line) when the recording cannot be read again."""
    from fuzzyh_batch.pipeline.loader import build_stage

    where = f"{run_dir / 'manifest.json'}"
    entry = _entries(manifest).get(recording)
    reader_item = (manifest.get("effective_pipeline") or {}).get("reader")
    if entry is None or not entry.get("path"):
        raise FuzzyhError(f"{where}: recording {recording!r}: no recording path in the manifest")
    if not reader_item:
        raise FuzzyhError(f"{where}: no effective_pipeline.reader to read recording {recording!r} with")
    path = Path(entry["path"])
    if not path.exists():
        raise FuzzyhError(f"{where}: recording {recording!r}: {path} not found (moved?)")
    reader = build_stage("reader", reader_item, where="reader", source=f"{where} (effective_pipeline)", base_dir=run_dir,
                         check_files=False).build()  # fmt: skip
    rails_for = _rails_source(run_dir, manifest, _mcap_of(entry, run_dir))
    source = reader.open(path)
    try:
        return cut_crops(source, requests, rails_for)
    finally:
        source.close()


# --- the page context -------------------------------------------------------------------------


def _card(obj: ReviewObject, report, crops: dict, mcap_url: str | None) -> dict:
    dets = report.run.detections
    true_of = dict(zip(report.matches.detection.tolist(), report.matches.truth.tolist())) if report.matches is not None else {}

    def true_at(row: int | None) -> float | None:
        """The true distance of the object a detection matched; None without truth, NaN unmatched."""
        if report.truth is None or row is None:
            return None
        return float(report.truth.distance_m[true_of[row]]) if row in true_of else math.nan

    shots = []
    for moment, row in obj.moments.items():
        crop = crops.get((obj.anchor, moment))
        ns = crop.timestamp_ns if crop is not None else int(round(float(dets.timestamp_s[row]) * 1e9))
        shots.append({
            "moment": MOMENTS[moment],
            "frame": int(dets.frame[row]),
            "time_s": float(dets.timestamp_s[row]),
            "rfc3339": rfc3339(ns),
            "src": None if crop is None else "data:image/jpeg;base64," + base64.b64encode(crop.jpeg).decode("ascii"),
            "width": None if crop is None else crop.width,
            "height": None if crop is None else crop.height,
            "scale": None if crop is None else crop.scale,
            "box_px": float(dets.xyxy[row, 3] - dets.xyxy[row, 1]),
            "truth": true_at(row),
            "foxglove": foxglove_url(mcap_url, ns) if mcap_url else None,
        })  # fmt: skip
    disagreement = obj.moments.get("disagreement")
    rows = [
        ("first sight", obj.first, true_at(obj.moments["first"])),
        ("closest", obj.closest, true_at(obj.moments["closest"])),
    ]
    if disagreement is not None:
        raw = {e: float(dets.distances[e][disagreement]) for e in dets.estimators}
        rows.append((f"largest disagreement (frame {int(dets.frame[disagreement])}, raw)", raw, true_at(disagreement)))
    return {
        "anchor": obj.anchor,
        "name": obj.name,
        "kind": obj.kind,
        "label": obj.label,
        "first_time_s": obj.first_time_s,
        "last_time_s": obj.last_time_s,
        "first_frame": obj.first_frame,
        "last_frame": obj.last_frame,
        "frames": obj.frames,
        "on_track_share": obj.on_track_share,
        "closing_speed_mps": obj.closing_speed_mps,
        "time_to_reach_s": obj.time_to_reach_s,
        "smoothed": obj.smoothed,
        "estimators": dets.estimators,
        "rows": [{"title": t, "values": [v.get(e, math.nan) for e in dets.estimators], "truth": tr} for t, v, tr in rows],
        "truth": report.truth is not None,
        "shots": shots,
    }


def _mcap_files(entry: dict | None, run_dir: Path, mcap_url: str | None) -> dict | None:
    if entry is None:
        return None
    mcap = _mcap_of(entry, run_dir)
    if mcap is None:
        return None
    layout = mcap.with_name(f"{entry.get('recording')}{LAYOUT_SUFFIX}")
    base = None if mcap_url is None else mcap_url.rstrip("/") + "/"
    return {
        "path": str(mcap.resolve()),
        "uri": mcap.resolve().as_uri(),
        "layout": str(layout.resolve()) if layout.exists() else None,
        "layout_uri": layout.resolve().as_uri() if layout.exists() else None,
        "url": None if base is None else base + quote(mcap.name),
    }


def _skipped(entry: dict) -> str:
    reasons = entry.get("skipped_reasons") or {}
    return ", ".join(f"{k}: {v}" for k, v in reasons.items()) if isinstance(reasons, dict) else ""


def page_context(report, config: PageConfig = PageConfig()) -> tuple[dict, int, list[str]]:
    """Everything the template shows, the number of crops cut, and notes for the terminal."""
    run = report.run
    manifest = run.manifest
    entries = _entries(manifest)
    dets = run.detections
    notes: list[str] = []
    specs: dict[str, Any] = {}
    recordings = []
    crops_cut = 0
    grouped = {g.recording: g for g in review_objects(run, config.clusters)}
    failed_only = [r for r in entries if r not in grouped]
    for rec_id in [*grouped, *failed_only]:
        entry = entries.get(rec_id)
        group: RecordingObjects | None = grouped.get(rec_id)
        mcap = _mcap_files(entry, run.directory, config.mcap_url)
        crops: dict = {}
        crop_note = None
        if group is not None and group.objects:
            requests = [
                CropRequest((o.anchor, m), int(dets.frame[row]), tuple(dets.xyxy[row].tolist()),
                            None if dets.on_track is None or not np.isfinite(dets.on_track[row]) else bool(dets.on_track[row] >= 0.5))
                for o in group.objects for m, row in o.moments.items()
            ]  # fmt: skip
            try:
                crops = recording_crops(run.directory, manifest, rec_id, requests)
            except (FuzzyhError, OSError) as exc:
                crop_note = f"no crops: {exc}"
                notes.append(f"{rec_id}: {crop_note}")
            crops_cut += len(crops)
        section = {
            "id": rec_id,
            "anchor": f"rec-{rec_id}",
            "status": (entry or {}).get("status", "-"),
            "frames_read": (entry or {}).get("frames_read"),
            "frames_skipped": (entry or {}).get("frames_skipped", 0),
            "skipped": _skipped(entry or {}),
            "partial_reason": (entry or {}).get("partial_reason"),
            "error": (entry or {}).get("error"),
            "detections": int((dets.recording == rec_id).sum()),
            "seconds": (entry or {}).get("seconds"),
            "path": (entry or {}).get("path"),
            "mcap": mcap,
            "kind": group.kind if group else None,
            "hidden": group.hidden_detections if group else 0,
            "crop_note": crop_note,
            "cards": [],
            "timeline": None,
            "distance": None,
        }
        if group is not None and group.objects:
            section["cards"] = [_card(o, report, crops, mcap["url"] if mcap else None) for o in group.objects]
            section["timeline"] = f"timeline-{len(specs)}"
            specs[section["timeline"]] = charts.timeline(group, dets, config.clusters.max_gap_frames)
            distance = charts.distance_over_time(group, dets, report.truth, report.matches)
            if distance is not None:
                section["distance"] = f"distance-{len(specs)}"
                specs[section["distance"]] = distance
        recordings.append(section)

    accuracy = None
    if report.accuracy is not None:
        accuracy = {"summary": detection_summary(report).replace("detection: ", ""), "tables": truth_tables(report)}
    context = {
        "title": f"{manifest.get('pipeline') or run.directory.name}: review",
        "generated": time.strftime("%Y-%m-%d %H:%M:%S"),
        "run": {
            "directory": str(run.directory.resolve()),
            "pipeline": manifest.get("pipeline"),
            "pipeline_file": manifest.get("pipeline_file"),
            "pipeline_hash": manifest.get("pipeline_hash"),
            "version": manifest.get("version"),
            "started": manifest.get("started"),
            "finished": manifest.get("finished"),
            "detections": len(dets),
            "estimators": dets.estimators,
            "tracked": run.tracked,
            "truth": None if report.truth_path is None else str(report.truth_path),
        },
        "recordings": recordings,
        "cards": sum(len(r["cards"]) for r in recordings),
        "notes": [*report.notes, *notes],
        "accuracy": accuracy,
        "specs": specs,
        "mcap_url": config.mcap_url,
    }
    return context, crops_cut, notes


def write_page(report, out_dir: Path, config: PageConfig = PageConfig()) -> PageResult:
    """Write ``out_dir/index.html`` for a report (see the module docstring)."""
    started = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    context, crops, notes = page_context(report, config)
    html = _environment().get_template(TEMPLATE).render(**context, vega_js=_vega_scripts())
    path = out_dir / PAGE_NAME
    tmp = path.with_name(f".{PAGE_NAME}.{os.getpid()}.tmp")
    tmp.write_text(html, encoding="utf-8")
    os.replace(tmp, path)
    return PageResult(path, context["cards"], crops, time.perf_counter() - started, notes)


_pending: tuple | None = None  # (report, out_dir, config) for the forked writer: inherited, not pickled


def _write_pending_page() -> PageResult:
    report, out_dir, config = _pending
    return write_page(report, out_dir, config)


def write_page_alongside(report, out_dir: Path, alongside: Callable[[], T], config: PageConfig = PageConfig()) -> tuple[T, PageResult]:
    """``alongside()`` (e.g. writing report.md and its plots) in this process while the page is
    written in a forked one, so that on two cores the report takes the longer of the two rather
    than their sum; one after the other where processes cannot be forked."""
    global _pending
    if "fork" not in multiprocessing.get_all_start_methods():
        return alongside(), write_page(report, out_dir, config)
    _pending = (report, Path(out_dir), config)
    try:
        with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("fork")) as pool:
            page = pool.submit(_write_pending_page)
            done = alongside()
            return done, page.result()
    finally:
        _pending = None
