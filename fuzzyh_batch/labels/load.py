"""One entry point for every boxes format: the format from the file, the file read once."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from fuzzyh_batch.labels.coco import is_coco, load_json, read_coco
from fuzzyh_batch.labels.csvfile import read_boxes_csv
from fuzzyh_batch.labels.openlabel import is_openlabel, stream_labels
from fuzzyh_batch.labels.table import BoxTable, LabelsError

FORMATS = ("auto", "csv", "coco", "openlabel")


def detect_format(path: Path) -> str:
    """csv for a .csv/.tsv/.txt file; for JSON, openlabel (an ``openlabel`` key) or coco
    (``images`` and ``annotations``)."""
    path = Path(path)
    if path.suffix.lower() in (".csv", ".tsv", ".txt"):
        return "csv"
    data = load_json(path)
    if is_openlabel(data):
        return "openlabel"
    if is_coco(data):
        return "coco"
    raise LabelsError(f"{path}: neither CSV, COCO (images, annotations) nor OpenLABEL (openlabel): set format")


def load_boxes(path, format: str = "auto", *, stream: str | None = None, labels=None, default_label: str = "person") -> BoxTable:
    """The boxes of a file; ``stream`` names the OpenLABEL camera stream, ``labels`` (OpenLABEL)
    keeps only objects of those types. Cached by path and modification time."""
    path = Path(path)
    try:
        stat = path.stat()
    except OSError as exc:
        raise LabelsError(f"{path}: cannot read: {exc.strerror or exc}") from None
    return _load(str(path), stat.st_mtime_ns, stat.st_size, format, stream, None if labels is None else tuple(labels), default_label)


@lru_cache(maxsize=8)
def _load(path: str, mtime_ns: int, size: int, format: str, stream, labels, default_label: str) -> BoxTable:
    p = Path(path)
    if format not in FORMATS:
        raise LabelsError(f"{p}: unknown format {format!r}; formats: {', '.join(FORMATS)}")
    kind = detect_format(p) if format == "auto" else format
    if kind == "csv":
        return read_boxes_csv(p, default_label)
    if kind == "openlabel":
        return stream_labels(p, stream, labels).boxes
    data = load_json(p)
    if not is_coco(data):
        raise LabelsError(f"{p}: not a COCO file: it needs 'images' and 'annotations'")
    return read_coco(p, data, default_label)
