"""COCO JSON (the dataset layout: ``images``, ``annotations``, ``categories``) as boxes.

* A box ``bbox: [x, y, w, h]`` is in COCO's pixel-corner coordinates (the image spans
  0..width); it becomes ``x1 = x - 0.5 ... x2 = x + w - 0.5`` in this project's pixel-centre
  coordinates. ``score`` is the annotation's (detector output) or 1; ``track_id`` (or
  ``instance_id``) is the object id; crowd regions (``iscrowd: 1``) are left out.
* Each box's frame: the image's file name (``name``, for frames read from image files), and its
  frame number (``frame``, for frames of a video or a bag): the image's ``frame_index`` or
  ``frame_id`` (COCO-VID, TAO) or else the number the file name ends with (``frame_000123.jpg``
  as CVAT exports a video), when there is one.
* A file with ``videos`` (COCO-VID) holds several recordings: a box's recording is the name of
  its image's video (without a file ending).
"""

from __future__ import annotations

import json
import re
from pathlib import Path, PurePosixPath

import numpy as np

from fuzzyh_batch.labels.table import BoxTable, LabelsError, check_boxes, object_ids

_LAST_NUMBER = re.compile(r"(\d+)(?!.*\d)")


def is_coco(data) -> bool:
    return isinstance(data, dict) and "images" in data and "annotations" in data


def _frame_number(image: dict) -> int | None:
    for key in ("frame_index", "frame_id"):
        if isinstance(image.get(key), int):
            return int(image[key])
    m = _LAST_NUMBER.search(PurePosixPath(str(image.get("file_name", ""))).stem)
    return int(m.group(1)) if m else None


def read_coco(path: Path, data: dict, default_label: str) -> BoxTable:
    path = Path(path)
    try:
        images = {img["id"]: img for img in data["images"]}
        categories = {c["id"]: str(c["name"]) for c in data.get("categories", [])}
        videos = {v["id"]: v for v in data.get("videos", []) or []}
    except (KeyError, TypeError):
        raise LabelsError(f"{path}: images/categories/videos: every entry needs an 'id' (and categories a 'name')") from None
    rows, names, frames, recordings, labels, scores, tracks, kept = [], [], [], [], [], [], [], []
    for i, ann in enumerate(data["annotations"]):
        if not isinstance(ann, dict) or ann.get("iscrowd"):
            continue
        image = images.get(ann.get("image_id"))
        if image is None:
            raise LabelsError(f"{path}: annotations[{i}]: image_id {ann.get('image_id')!r} is not in images")
        bbox = ann.get("bbox")
        if not (isinstance(bbox, list) and len(bbox) == 4):
            raise LabelsError(f"{path}: annotations[{i}]: bbox must be [x, y, width, height]")
        try:
            x, y, w, h = (float(v) for v in bbox)
            scores.append(float(ann.get("score", 1.0)))
        except (TypeError, ValueError):
            raise LabelsError(f"{path}: annotations[{i}]: bbox and score must be numbers") from None
        rows.append((x - 0.5, y - 0.5, x + w - 0.5, y + h - 0.5))
        kept.append(i)
        names.append(PurePosixPath(str(image.get("file_name", ""))).name or None)
        frames.append(_frame_number(image))
        video = videos.get(image.get("video_id"))
        recordings.append(None if video is None else PurePosixPath(str(video.get("name", video.get("file_name", video["id"])))).stem)
        labels.append(categories.get(ann.get("category_id"), default_label))
        tracks.append(ann.get("track_id", ann.get("instance_id")))
    n = len(rows)
    xyxy = np.array(rows, dtype=np.float64).reshape(n, 4)
    check_boxes(xyxy, str(path), [f"annotations[{i}]" for i in kept])
    obj = np.full(n, -1, dtype=np.int64)
    tracked = [i for i, t in enumerate(tracks) if t is not None]
    if tracked:
        obj[tracked] = object_ids([str(tracks[i]) for i in tracked])
    frame = np.array(frames, dtype=np.int64) if n and all(f is not None for f in frames) else None
    name = np.array(names, dtype=object) if n and all(nm is not None for nm in names) else None
    recording = np.array(recordings, dtype=object) if n and all(r is not None for r in recordings) else None
    return BoxTable(path, xyxy, np.array(scores, dtype=np.float64), np.array(labels, dtype=object), obj, frame, None, name, recording)


def load_json(path: Path):
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except OSError as exc:
        raise LabelsError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise LabelsError(f"{path}: not valid JSON: {exc}") from None
