"""The run manifest: per recording, what happened (``manifest.json`` in the output folder)."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

MANIFEST_NAME = "manifest.json"
STATUS_OK, STATUS_PARTIAL, STATUS_FAILED = "ok", "partial", "failed"


def read_manifest(output_dir: Path) -> dict[str, Any]:
    """The manifest of an output folder, or an empty one when there is none (or it is unreadable:
    a damaged manifest must not stop a new run)."""
    path = Path(output_dir) / MANIFEST_NAME
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {"recordings": []}
    if not isinstance(data, dict) or not isinstance(data.get("recordings"), list):
        return {"recordings": []}
    return data


def write_manifest(output_dir: Path, data: dict[str, Any]) -> Path:
    """Write atomically (temporary file + rename): a reader never sees half a manifest."""
    path = Path(output_dir) / MANIFEST_NAME
    tmp = path.with_name(f".{MANIFEST_NAME}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n")
    os.replace(tmp, path)
    return path


def now_iso() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")
