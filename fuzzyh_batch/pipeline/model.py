"""The validated pipeline: which stages, with which parameters, over which inputs."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fuzzyh_batch.motion.pitch import MotionParams
from fuzzyh_batch.params import StageParams
from fuzzyh_batch.plugins.manager import StageSpec

# The keys of a pipeline file, with what each means (listed in the generated reference).
TOP_LEVEL_DOCS = {
    "name": "name of the run (default: the file name); recorded in the manifest",
    "inputs": "recordings: files, folders or globs, relative to the pipeline file; `--input` replaces them",
    "reader": "the reader stage: `{use: NAME, ...parameters}`; required",
    "detector": "the detector stage; required",
    "rails": "the rail finder stage; optional (without it `on_track` is empty)",
    "motion": "how the camera's pitch is measured on the rails near it, per frame (`pitch_offset_px`, and what the estimators with `compensate: rails` correct their foot points by): `{pitch: rails, calibration: FILE, hold_frames: 5, ...}`; optional (default: measured whenever there is a rail finder and a calibration); see Motion below",
    "estimators": "list of distance estimators, all run on every detection; `name:` (default the `use` value) must be unique and names the CSV column `distance_<name>`",
    "tracker": "the tracker stage; optional (without it there are no tracks: no `track` and `smoothed_<name>` columns, no `<recording>.tracks.csv`)",
    "writers": "list of writer stages (default `[{use: csv}]`)",
    "output": "output folder, relative to the pipeline file (default `out`); `--output` replaces it",
}
TOP_LEVEL_KEYS = tuple(TOP_LEVEL_DOCS)
SINGLE_STAGE_KEYS = {"reader": "reader", "detector": "detector", "rails": "rails", "tracker": "tracker"}
LIST_STAGE_KEYS = {"estimators": "estimator", "writers": "writer"}


@dataclass(frozen=True)
class StageConfig:
    """One configured stage of a pipeline."""

    kind: str
    use: str
    name: str
    spec: StageSpec
    params: StageParams
    where: str  # how error messages name it, e.g. "estimators[1] (fuzzyh)"

    def build(self) -> Any:
        """A fresh instance of the stage (the runner calls this once per recording)."""
        return self.spec.build(self.params)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"use": self.use}
        if self.name != self.use:
            out["name"] = self.name
        out.update(self.params.model_dump(mode="json"))
        return out


@dataclass(frozen=True)
class Pipeline:
    name: str
    source: str  # the pipeline file (or a description of where the text came from)
    base_dir: Path
    inputs: tuple[str, ...]
    reader: StageConfig
    detector: StageConfig
    rails: StageConfig | None
    estimators: tuple[StageConfig, ...]
    writers: tuple[StageConfig, ...]
    output: Path
    motion: MotionParams = field(default_factory=MotionParams)
    raw: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)
    tracker: StageConfig | None = None

    @property
    def estimator_names(self) -> list[str]:
        return [e.name for e in self.estimators]

    def stages(self) -> list[StageConfig]:
        out = [self.reader, self.detector]
        if self.rails is not None:
            out.append(self.rails)
        out += list(self.estimators)
        if self.tracker is not None:
            out.append(self.tracker)
        return out + list(self.writers)

    def to_dict(self) -> dict[str, Any]:
        """The effective pipeline: every stage with every parameter, defaults filled in. The
        optional tracker appears only when there is one, so that a pipeline without it keeps
        the hash it had before trackers existed (and ``--resume`` keeps its finished work)."""
        out = {
            "name": self.name,
            "inputs": list(self.inputs),
            "reader": self.reader.to_dict(),
            "detector": self.detector.to_dict(),
            "rails": None if self.rails is None else self.rails.to_dict(),
            "estimators": [e.to_dict() for e in self.estimators],
            "writers": [w.to_dict() for w in self.writers],
            "motion": self.motion.model_dump(mode="json"),
            "output": str(self.output),
        }
        if self.tracker is not None:
            out["tracker"] = self.tracker.to_dict()
        return out

    def hash(self) -> str:
        """A hash of what decides a recording's results: the stages and their parameters
        (not the inputs or the output folder, so that adding recordings keeps ``--resume``
        valid for those already done)."""
        effective = self.to_dict()
        effective.pop("inputs")
        effective.pop("output")
        effective.pop("name")
        text = json.dumps(effective, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]
