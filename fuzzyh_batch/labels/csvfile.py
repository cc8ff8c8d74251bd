"""CSV files of boxes: a header naming the columns, any of the usual delimiters.

A boxes CSV has ``x1, y1, x2, y2`` and ``frame`` or ``timestamp_s`` (or both), and may have
``recording``, ``label``, ``score`` and ``object``. This project's results CSV and the scenario
generator's ``truth.csv`` are both such files (truth.csv has no label: every row is a person).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from fuzzyh_batch.errors import FuzzyhError
from fuzzyh_batch.labels.table import BoxTable, LabelsError, check_boxes, object_ids, seconds_to_ns

DELIMITERS = (",", ";", "\t", "|")  # the csv writer's ``delimiter`` may be any one character
BOX_COLUMNS = ("x1", "y1", "x2", "y2")


def read_csv_columns(
    path: Path, required: tuple[str, ...], error: type[FuzzyhError] = LabelsError
) -> tuple[list[str], dict[str, list[str]]] | None:
    """Header and columns of a CSV, or None when its header lacks a required column. The
    delimiter is the one that splits the header into the required columns. A row with another
    number of fields than the header is an ``error`` naming the line."""
    with open(path, newline="", encoding="utf-8") as f:
        first = f.readline()
        delimiter = next((d for d in DELIMITERS if set(required) <= set(first.rstrip("\r\n").split(d))), None)
        if delimiter is None:
            return None
        f.seek(0)
        reader = csv.reader(f, delimiter=delimiter)
        header = next(reader)
        columns: dict[str, list[str]] = {h: [] for h in header}
        for line, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) != len(header):
                raise error(f"{path}: line {line}: {len(row)} fields, the header has {len(header)}")
            for h, v in zip(header, row):
                columns[h].append(v)
    return header, columns


def _numbers(values: list[str], path: Path, column: str, empty: float | None = None) -> np.ndarray:
    out = np.empty(len(values), dtype=np.float64)
    for i, v in enumerate(values):
        v = v.strip()
        if v == "" and empty is not None:
            out[i] = empty
            continue
        try:
            out[i] = float(v)
        except ValueError:
            raise LabelsError(f"{path}: line {i + 2}: column {column!r}: {v!r} is not a number") from None
    return out


def read_boxes_csv(path: Path, default_label: str) -> BoxTable:
    path = Path(path)
    try:
        read = read_csv_columns(path, BOX_COLUMNS)
    except (OSError, UnicodeDecodeError) as exc:
        raise LabelsError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    if read is None:
        raise LabelsError(f"{path}: not a boxes CSV: the header must have the columns x1,y1,x2,y2 and frame or timestamp_s")
    header, cols = read
    if "frame" not in cols and "timestamp_s" not in cols:
        raise LabelsError(f"{path}: the header has neither 'frame' nor 'timestamp_s': nothing tells which frame a box is in")
    n = len(cols["x1"])
    xyxy = np.stack([_numbers(cols[c], path, c) for c in BOX_COLUMNS], axis=1).reshape(n, 4)
    check_boxes(xyxy, str(path), [f"line {i + 2}" for i in range(n)])
    frame = timestamp = None
    if "frame" in cols:
        values = _numbers(cols["frame"], path, "frame")
        if not (values == np.round(values)).all() or (values < 0).any():
            i = int(np.flatnonzero((values != np.round(values)) | (values < 0))[0])
            raise LabelsError(f"{path}: line {i + 2}: column 'frame': {cols['frame'][i]!r} is not a frame index (0, 1, 2, ...)")
        frame = values.astype(np.int64)
    if "timestamp_s" in cols:
        try:
            timestamp = np.array([seconds_to_ns(v) for v in cols["timestamp_s"]], dtype=np.int64)
        except ValueError as exc:
            raise LabelsError(f"{path}: column 'timestamp_s': {exc}") from None
    labels = cols.get("label")
    label = np.array([v if v != "" else default_label for v in labels] if labels else [default_label] * n, dtype=object)
    score = _numbers(cols["score"], path, "score", empty=1.0) if "score" in cols else np.ones(n)
    obj = object_ids(cols["object"]) if "object" in cols else np.full(n, -1, dtype=np.int64)
    recording = np.array(cols["recording"], dtype=object) if "recording" in cols else None
    return BoxTable(path, xyxy, score, label, obj, frame, timestamp, None, recording)
